"""MJX backend: agreement with MuJoCo C on a short rollout, and sharding over devices.

MJX compiles the whole step for the CPU (about a minute here), so the scene is the fingertip-only
variant of the hand–object scene (``contact_bodies=FINGER_DISTALS``: the same model, fewer contact
pairs) and the rollouts are short.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from patchtree_jax.sim.controller import grasp_command
from patchtree_jax.sim.demo_grasp import closed_hand_sphere_grasp, sphere_scene
from patchtree_jax.sim.disturbance import Disturbance
from patchtree_jax.sim.rollout import rollout
from patchtree_jax.sim.scene import FINGER_DISTALS

#: Agreement tolerance of the object's position (palm frame) after 0.2 s: MJX runs float32.
POSITION_TOL_M = 2e-3


def _setup():
    grasp = closed_hand_sphere_grasp(sphere_scene(0.03, 0.1))
    scene = sphere_scene(0.03, 0.1, contact_bodies=FINGER_DISTALS)
    q = np.array([grasp.hand.qpos[n] for n in scene.hand_joint_names])
    cmd = grasp_command(
        scene,
        q,
        grasp.hand.object_pos,
        grasp.hand.object_quat_wxyz,
        grasp.points,
        grasp.normals,
        grasp.hand.fingers,
    )
    return scene, cmd


def test_mjx_agrees_with_mujoco_c():
    """Held (balancing set-points) and dropped (fingers opened): same outcome, positions within 2 mm."""
    scene, cmd = _setup()
    qpos = np.stack([cmd.qpos, cmd.qpos])
    ctrl = np.stack([cmd.ctrl, np.zeros_like(cmd.ctrl)])
    kw = dict(duration=0.2, record_every=5, records_per_chunk=20)
    ref = rollout(scene, qpos, ctrl, Disturbance.none(2), backend="mujoco", **kw)
    got = rollout(scene, qpos, ctrl, Disturbance.none(2), backend="mjx", **kw)
    assert got.sensordata.shape == ref.sensordata.shape
    np.testing.assert_allclose(got.time, ref.time, atol=1e-6)
    sl = scene.sensor_object_pos
    start = ref.sensordata[:, 0, sl]
    moved_ref = np.linalg.norm(ref.sensordata[:, -1, sl] - start, axis=-1)
    moved_mjx = np.linalg.norm(got.sensordata[:, -1, sl] - start, axis=-1)
    held_ref, held_mjx = moved_ref < 5e-3, moved_mjx < 5e-3
    assert held_ref.tolist() == [True, False]
    assert held_mjx.tolist() == held_ref.tolist()
    assert abs(moved_mjx[0] - moved_ref[0]) < POSITION_TOL_M


SHARD_SCRIPT = textwrap.dedent(
    """
    import json, sys
    import numpy as np
    sys.path.insert(0, {tests!r})
    from test_sim_mjx import _setup
    from patchtree_jax.sim.disturbance import Disturbance
    from patchtree_jax.sim.rollout import rollout
    import jax
    assert len(jax.devices()) == 4, jax.devices()
    scene, cmd = _setup()
    b = 6  # not a multiple of 4: exercises the padding
    dist = Disturbance.none(b, t_start=0.02)
    dist = dist.take(np.arange(b))
    force = np.zeros((b, 3)); force[np.arange(b), np.arange(b) % 3] = 1.0
    from dataclasses import replace
    dist = replace(dist, force_dir=force, force_rate=np.linspace(0.0, 20.0, b))
    qpos = np.tile(cmd.qpos, (b, 1)); ctrl = np.tile(cmd.ctrl, (b, 1))
    kw = dict(duration=0.05, record_every=5, records_per_chunk=10, backend="mjx")
    one = rollout(scene, qpos, ctrl, dist, devices=1, **kw).sensordata
    four = rollout(scene, qpos, ctrl, dist, devices=4, **kw).sensordata
    pos, touch = scene.sensor_object_pos, scene.sensor_touch
    print(json.dumps({{"pos_diff": float(np.abs(one[..., pos] - four[..., pos]).max()),
                       "touch_diff": float(np.abs(one[..., touch] - four[..., touch]).max()),
                       "touch_max": float(np.abs(one[..., touch]).max()),
                       "shape": list(one.shape),
                       "spread": float(np.ptp(one[:, -1, :3], axis=0).max())}}))
    """
)


@pytest.mark.slow
def test_mjx_sharding_over_four_devices_matches_one():
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4", JAX_PLATFORMS="cpu")
    env.setdefault("MUJOCO_GL", "disable")
    script = SHARD_SCRIPT.format(tests=os.path.dirname(__file__))
    proc = subprocess.run(
        [sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=900
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["shape"] == [6, 5, 12]
    assert out["spread"] > 0, out  # the rollouts differ from each other...
    # ...and each is the same on 1 and 4 devices up to float32 rounding: XLA compiles a per-device
    # batch of 2 to other vector code than a batch of 6, so bitwise identity is not guaranteed;
    # positions agree to 10 µm, contact forces to 1e-2 of their size.
    assert out["pos_diff"] < 1e-5, out
    assert out["touch_diff"] < 1e-2 * max(out["touch_max"], 1.0), out
