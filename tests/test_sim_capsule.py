"""Capsule fingertips (``build_scene(fingertip_shape=...)``): fit, pads, a held grasp (MuJoCo C)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from patchtree_jax.errors import SimulationError
from patchtree_jax.sim.controller import grasp_command
from patchtree_jax.sim.demo_grasp import closed_hand_sphere_grasp, sphere_scene
from patchtree_jax.sim.disturbance import Disturbance
from patchtree_jax.sim.fingertip_shape import capsule_fit
from patchtree_jax.sim.protocols import ProtocolConfig, analyse, build_batch
from patchtree_jax.sim.rollout import rollout
from patchtree_jax.sim.scene import FINGER_DISTALS

PAD_TOLERANCE = 2e-3


def _segment_distance(point, p0, p1):
    d = p1 - p0
    t = np.clip((point - p0) @ d / max(d @ d, 1e-18), 0.0, 1.0)
    return float(np.linalg.norm(point - (p0 + t * d)))


@pytest.mark.parametrize("body", FINGER_DISTALS)
def test_capsule_fit_follows_the_distal_mesh_and_its_pad(body):
    from scipy.spatial import ConvexHull

    from patchtree_jax.hand.model import (
        derive_pad,
        distal_collision_geom,
        geom_mesh_vertices_in_body,
        load_shadow_hand,
    )

    fit = capsule_fit(body)
    assert 0.005 < fit.radius < 0.012 and 0.003 < fit.half_length < 0.012
    # measured here, from the IK's pad and the shipped mesh, not from the fit's own figures:
    # the pad point the IK puts on the object lies on the capsule, the normals agree
    model = load_shadow_hand()
    pad, pad_normal = derive_pad(model, body)
    assert abs(_segment_distance(pad, fit.p0, fit.p1) - fit.radius) < 1e-4
    d = fit.p1 - fit.p0
    t = np.clip((pad - fit.p0) @ d / (d @ d), 0.0, 1.0)
    outward = pad - (fit.p0 + t * d)
    cos = outward @ pad_normal / np.linalg.norm(outward)
    assert np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))) < 10.0
    # the hull's vertices stay close to the capsule surface
    verts = geom_mesh_vertices_in_body(model, distal_collision_geom(model, body))
    hull_verts = verts[ConvexHull(verts).vertices]
    along = np.clip((hull_verts - fit.p0) @ d / (d @ d), 0.0, 1.0)
    gaps = np.linalg.norm(hull_verts - (fit.p0 + along[:, None] * d), axis=1) - fit.radius
    assert np.sqrt(np.mean(gaps**2)) < 2e-3 and np.abs(gaps).max() < 5e-3


@pytest.mark.parametrize("shape", ["capsule", "sphere"])
def test_scene_pairs_use_the_primitive_through_the_pad_sites(shape):
    scene = sphere_scene(0.03, 0.1, contact_bodies=FINGER_DISTALS, fingertip_shape=shape)
    model = scene.model
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    kind = mujoco.mjtGeom.mjGEOM_CAPSULE if shape == "capsule" else mujoco.mjtGeom.mjGEOM_SPHERE
    hand = [
        g1 if model.geom_bodyid[g1] != scene.object_body else g2
        for g1, g2 in zip(model.pair_geom1, model.pair_geom2, strict=True)
    ]
    assert len(hand) == len(FINGER_DISTALS)
    assert all(model.geom_type[g] == kind for g in hand)
    assert {model.body(model.geom_bodyid[g]).name for g in hand} == set(FINGER_DISTALS)
    for g in hand:
        pad = data.site_xpos[model.site(f"{model.body(model.geom_bodyid[g]).name}_pad").id]
        centre, axis = data.geom_xpos[g], data.geom_xmat[g].reshape(3, 3)[:, 2]
        half = model.geom_size[g, 1] if shape == "capsule" else 0.0
        gap = _segment_distance(pad, centre - half * axis, centre + half * axis) - model.geom_size[g, 0]
        assert abs(gap) < PAD_TOLERANCE
    assert np.isclose(model.body_mass.sum(), sphere_scene(0.03, 0.1).model.body_mass.sum())
    with pytest.raises(SimulationError):
        sphere_scene(0.03, 0.1, fingertip_shape="box")


@pytest.mark.parametrize(
    ("kwargs", "hull_normals"),
    [
        # the protocols' scene: every hand geom, 64-vertex hull, the sphere's exact normals
        ({}, False),
        # bench_sim's tips-capsule: fingertips only, 32-vertex hull, the hull's normals
        ({"contact_bodies": FINGER_DISTALS, "max_hull_vertices": 32}, True),
    ],
    ids=["all-bodies", "tips-hull32"],
)
def test_capsule_tips_hold_and_open_hand_drops(kwargs, hull_normals):
    """Held for 0.5 s with the balancing set-points on capsule tips; all set-points zero drops it."""
    scene = sphere_scene(0.03, 0.1, fingertip_shape="capsule", **kwargs)
    hull = kwargs.get("max_hull_vertices", 64)
    closing = sphere_scene(0.03, 0.1, fingertip_shape="capsule", max_hull_vertices=hull)
    grasp = closed_hand_sphere_grasp(closing, hull_normals=hull_normals)
    hand = grasp.hand
    q = np.array([hand.qpos[n] for n in scene.hand_joint_names])
    cmd = grasp_command(
        scene, q, hand.object_pos, hand.object_quat_wxyz, grasp.points, grasp.normals, hand.fingers
    )
    assert not cmd.saturated
    qpos = np.stack([cmd.qpos, cmd.qpos])
    ctrl = np.stack([cmd.ctrl, np.zeros_like(cmd.ctrl)])
    trace = rollout(scene, qpos, ctrl, Disturbance.none(2), duration=0.5, backend="mujoco")
    layout = build_batch(scene, [cmd], ProtocolConfig.quick())[3]
    layout = type(layout)(np.zeros(2, int), np.array([1, 1]), np.array([[0, 0, 1.0]] * 2), ["z", "z"])
    out = analyse(scene, trace, Disturbance.none(2), layout, ProtocolConfig(settle_time=0.0))
    assert out["displacement"][0].max() < 2e-3
    assert not out["dropped"][0]
    assert out["dropped"][1]
    # the three closing fingertips press on the object at the end
    touch = trace.sensordata[0, -1, scene.sensor_touch]
    assert np.all(touch[:3] > 0.2)
