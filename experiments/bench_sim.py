"""Environment steps per second of the hand–object scene with the object held: MJX vs MuJoCo C.

Scene: the Shadow Hand holding a 6 cm, 100 g sphere (64-vertex hull) between thumb, first and
middle fingers (``sim.demo_grasp``), set-points from the balancing-force controller (squeeze 2),
settled for 0.2 s in MuJoCo C before timing, so every rollout starts with the object held and
several active contacts (printed). Contact configurations:

* ``full``: every hand collision geom beyond the wrist paired with the object (the protocols' scene);
* ``fingertips``: only the five distal geoms paired with the object;
* ``tips-lite``: fingertips, 32-vertex hulls for the object and the fingertips, and 4 Newton /
  4 line-search iterations (a speed setting: coarser hulls and solver);
* ``tips-capsule``: fingertips only, each a capsule fitted to its distal mesh
  (``build_scene(fingertip_shape="capsule")``, surface through the IK's pad point), against a
  32-vertex object hull: MJX's ``capsule_convex`` instead of the mesh–mesh separating-axis test;
  the default 8 Newton / 8 line-search iterations;
* ``tips-capsule-lite``: the same with tips-lite's 4 / 4 iterations. With capsule tips (at most
  two contact points per fingertip instead of a patch) 4 iterations hold the object only
  marginally in MuJoCo C (it jitters by a few mm; ``tips-capsule`` holds within 0.3 mm over 1 s).

For the primitive fingertips the demo grasp is closed on the benchmarked scene's own fingertip
shape and object hull, with the hull's contact normals (``closed_hand_sphere_grasp(hull_normals=True)``);
the mesh configs keep the grasp they were measured with.

MJX: ``jax.vmap`` over the batch, ``lax.scan`` over steps, one compiled call of ``--steps`` steps
(timed after a warm-up call; ``block_until_ready``). MuJoCo C: ``mujoco.rollout`` with one thread
and with all cores, same model, same initial state. Run unchanged on CPU (tiny batches) or GPU
(batches 1024, 4096, 8192)::

    python experiments/bench_sim.py [--quick] [--out experiments/results/bench_sim.txt]
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import time

import mujoco
import numpy as np


def hull_vertices(scene) -> np.ndarray:
    """``[k, 3]`` vertices of the scene's (first) object collision hull, object frame."""
    model = scene.model
    geom = next(g for g in range(model.ngeom) if model.geom_bodyid[g] == scene.object_body)
    mesh = model.geom_dataid[geom]
    graph = model.mesh_graph[model.mesh_graphadr[mesh] :]
    nvert = int(graph[0])  # graph: numvert, numface, vert_edgeadr[numvert], vert_globalid[numvert], ...
    verts = model.mesh_vert[model.mesh_vertadr[mesh] + graph[2 + nvert : 2 + 2 * nvert]]
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, model.geom_quat[geom])
    return verts @ rot.reshape(3, 3).T + model.geom_pos[geom]


def held_state(scene, settle: float = 0.2):
    """Full-physics state ``[nstate]`` of the scene with the demo grasp held after ``settle`` s."""
    from patchtree_jax.sim.controller import grasp_command
    from patchtree_jax.sim.demo_grasp import closed_hand_sphere_grasp, sphere_scene

    if scene.fingertip_shape == "mesh":
        grasp = closed_hand_sphere_grasp(sphere_scene(0.03, 0.1))
    else:
        # primitive fingertips: closed on the same fingertip shape and object hull, so that the
        # fingertips start on the hull, with the hull's normals there (a 32-vertex hull is up to
        # ~30 degrees off the sphere: the sphere's normals put a capsule's force outside its cone)
        grasp = closed_hand_sphere_grasp(
            sphere_scene(0.03, 0.1, fingertip_shape=scene.fingertip_shape, pieces=[hull_vertices(scene)]),
            hull_normals=True,
        )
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
    model = scene.model
    data = mujoco.MjData(model)
    data.qpos[:] = cmd.qpos
    data.ctrl[:] = cmd.ctrl
    a = scene.object_qpos_adr
    start = data.qpos[a : a + 3].copy()
    for _ in range(int(settle / model.opt.timestep)):
        mujoco.mj_step(model, data)
    mujoco.mj_forward(model, data)
    hand_object = sum(
        1
        for c in data.contact[: data.ncon]
        if scene.object_body in (model.geom_bodyid[c.geom1], model.geom_bodyid[c.geom2])
    )
    moved = float(np.linalg.norm(data.qpos[a : a + 3] - start))
    return data, cmd.ctrl, hand_object, moved


def bench_c(model, data0, ctrl, batch: int, steps: int, threads: int) -> float:
    from mujoco import rollout

    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.zeros(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data0, state, spec)
    states = np.tile(state, (batch, 1))
    control = np.tile(ctrl, (batch, steps, 1))
    datas = [mujoco.MjData(model) for _ in range(threads)]
    rollout.rollout(model, datas, states[:1], control[:1, :10])  # warm-up
    t = time.perf_counter()
    rollout.rollout(model, datas, states, control)
    return batch * steps / (time.perf_counter() - t)


def bench_mjx(model, data0, ctrl, batch: int, steps: int) -> tuple[float, float, int, int]:
    """(steps/s, warm-up s (compile + 2 calls), active contacts at the start, and in MJX at the end).

    The end count is that of rollout 0 after the three calls (3 ``steps`` steps of MJX physics).
    """
    import jax
    import jax.numpy as jnp

    with contextlib.redirect_stdout(sys.stderr):
        from mujoco import mjx
    mx = mjx.put_model(model)
    d0 = mjx.put_data(model, data0)
    d0 = d0.replace(ctrl=jnp.asarray(ctrl, dtype=d0.qpos.dtype))
    batched = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (batch, *x.shape)), d0)

    @jax.jit
    def run(d):
        def body(d, _):
            return jax.vmap(mjx.step, in_axes=(None, 0))(mx, d), None

        return jax.lax.scan(body, d, None, length=steps)[0]

    t = time.perf_counter()
    out = jax.block_until_ready(run(batched))
    out = jax.block_until_ready(run(out))  # the output's types may differ from put_data's: 2nd trace
    compile_s = time.perf_counter() - t
    t = time.perf_counter()
    out = jax.block_until_ready(run(out))
    rate = batch * steps / (time.perf_counter() - t)
    contact = d0._impl.contact
    active = int(np.sum(np.asarray(contact.dist) < 0))
    active_end = int(np.sum(np.asarray(out._impl.contact.dist[0]) < 0))
    return rate, compile_s, active, active_end


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny batches and few steps")
    parser.add_argument("--out", help="also write the table to this file")
    parser.add_argument(
        "--configs", default="full,fingertips,tips-lite,tips-capsule", help="comma-separated, see above"
    )
    args = parser.parse_args(argv)

    import jax

    from patchtree_jax.sim.demo_grasp import sphere_scene
    from patchtree_jax.sim.scene import FINGER_DISTALS

    backend = jax.default_backend()
    on_gpu = backend == "gpu"
    if on_gpu:
        batches, steps, c_batch, c_steps = [1024, 4096, 8192], 200, 512, 200
    else:
        batches, steps, c_batch, c_steps = ([8], 20, 32, 100) if args.quick else ([16, 64], 50, 64, 200)
    if on_gpu and args.quick:
        batches, steps = [1024, 8192], 100
    threads = os.cpu_count() or 1
    lines = [
        f"bench_sim: JAX backend {backend} ({jax.devices()[0].device_kind}), {threads} CPU threads, "
        f"mujoco {mujoco.__version__}, load average {os.getloadavg()[0]:.1f}",
        f"{'config':<17} {'contacts':>8} {'engine':<22} {'batch':>6} {'steps':>6} "
        f"{'env-steps/s':>13} {'compile s':>9}",
    ]
    print(*lines, sep="\n", flush=True)
    for config in args.configs.split(","):
        kwargs = {
            "full": {},
            "fingertips": {"contact_bodies": FINGER_DISTALS},
            "tips-lite": {
                "contact_bodies": FINGER_DISTALS,
                "max_hull_vertices": 32,
                "fingertip_hull_vertices": 32,
                "solver_iterations": 4,
                "ls_iterations": 4,
            },
            "tips-capsule": {
                "contact_bodies": FINGER_DISTALS,
                "fingertip_shape": "capsule",
                "max_hull_vertices": 32,
            },
            "tips-capsule-lite": {
                "contact_bodies": FINGER_DISTALS,
                "fingertip_shape": "capsule",
                "max_hull_vertices": 32,
                "solver_iterations": 4,
                "ls_iterations": 4,
            },
        }[config]
        scene = sphere_scene(0.03, 0.1, **kwargs)
        data, ctrl, contacts, moved = held_state(scene)
        model = scene.model
        print(f"# {config}: object moved {moved * 1e3:.2f} mm while settling (MuJoCo C)", flush=True)
        rows = []
        for n_thr, label in ((1, "mujoco.rollout 1 thr"), (threads, f"mujoco.rollout {threads} thr")):
            rate = bench_c(model, data, ctrl, c_batch, c_steps, n_thr)
            rows.append(
                f"{config:<17} {contacts:>8} {label:<22} {c_batch:>6} {c_steps:>6} {rate:>13,.0f} {'-':>9}"
            )
            print(rows[-1], flush=True)
        c_threaded = rate
        for batch in batches:
            rate, compile_s, active, active_end = bench_mjx(model, data, ctrl, batch, steps)
            rows.append(
                f"{config:<17} {active:>8} {'mjx vmap+scan':<22} {batch:>6} {steps:>6} "
                f"{rate:>13,.0f} {compile_s:>9.1f}"
                f"   ({rate / c_threaded:.1f}x threaded C; {active_end} contacts after {3 * steps} MJX steps)"
            )
            print(rows[-1], flush=True)
        lines += rows
    if args.out:
        with open(args.out, "w") as handle:
            handle.write("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
