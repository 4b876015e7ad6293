"""Benchmark: Shadow Hand feasibility checks per second, batched JAX IK vs the per-candidate CPU solver.

Candidates are three-finger grasps on a 7 cm sphere (a thumb contact at a random direction, two
finger contacts around the antipode, 20-120 degrees apart, with random jitter), so that some
are feasible and some are not. Every candidate is solved for every finger assignment (``--assignments``)
from every start (``--starts``):

* ``jax IK``: ``solve_batch`` (IK only), batched over candidates x assignments x starts, without and
  with the penetration penalty (the CPU reference solves the problem without it);
* ``jax check_grasps``: the full check (IK + exact penetration test of the best solutions);
* ``cpu reference IK``: ``solve_ik_cpu`` (MuJoCo C kinematics, ``mj_jacSite``,
  ``mujoco.minimize.least_squares``) for the same assignments and starts, one problem at a time.

Run: ``python experiments/bench_ik.py [--quick] [--out FILE]``; runs unchanged on a CUDA machine.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import jax
import numpy as np
import trimesh

from patchtree_jax.hand import check_grasps, finger_assignments
from patchtree_jax.hand.check import NORMAL_TOL_DEG, POSITION_TOL_M
from patchtree_jax.hand.ik_cpu import solve_ik_cpu
from patchtree_jax.hand.ik_jax import solve_batch, start_postures
from patchtree_jax.hand.penetration import object_distance

RADIUS = 0.035


def sphere_candidates(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` thumb-versus-two-fingers grasps ``[n, 3, 3]`` on the sphere (points, outward normals)."""
    rng = np.random.default_rng(seed)
    thumb = rng.normal(size=(n, 3))
    thumb /= np.linalg.norm(thumb, axis=1, keepdims=True)
    helper = np.where(np.abs(thumb[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    side = np.cross(thumb, helper)
    side /= np.linalg.norm(side, axis=1, keepdims=True)
    half = np.radians(rng.uniform(10.0, 60.0, size=(n, 1)))
    dirs = [thumb]
    for sign in (1.0, -1.0):
        d = -thumb * np.cos(half) + sign * side * np.sin(half) + 0.15 * rng.normal(size=(n, 3))
        dirs.append(d / np.linalg.norm(d, axis=1, keepdims=True))
    normals = np.stack(dirs, axis=1)
    return RADIUS * normals, normals


def default_chunk(problems_per_candidate: int) -> int:
    if jax.default_backend() == "cpu":
        return 32
    try:
        limit = jax.devices()[0].memory_stats()["bytes_limit"]
    except Exception:  # noqa: BLE001 - memory stats are optional
        limit = 16 * 2**30
    per_problem = 200_000  # bytes, generous (residual/Jacobian buffers of the unrolled LM step)
    return int(max(16, min(4096, 0.25 * limit / (per_problem * problems_per_candidate))))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes (CI smoke run)")
    parser.add_argument("--out", help="also write the table to this file")
    parser.add_argument("--candidates", type=int, default=None, help="candidates for the JAX rows")
    parser.add_argument("--cpu-candidates", type=int, default=None, help="candidates for the CPU row")
    parser.add_argument("--starts", type=int, default=4)
    parser.add_argument("--assignments", default="sensible", choices=["consecutive", "sensible", "all"])
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    backend = jax.default_backend()
    on_cpu = backend == "cpu"
    n_jax = args.candidates or (32 if args.quick else (32 if on_cpu else 8192))
    n_cpu = args.cpu_candidates or (2 if args.quick else 8)
    table = finger_assignments(3, args.assignments)
    starts = start_postures(args.starts, args.seed)
    per_cand = len(table) * len(starts)
    chunk = min(default_chunk(per_cand), n_jax)

    sphere = trimesh.creation.icosphere(subdivisions=4, radius=RADIUS)
    points, normals = sphere_candidates(n_jax, args.seed)
    sdf = object_distance(sphere.vertices, sphere.faces).sdf_grid()

    lines = []

    def emit(text: str = "") -> None:
        print(text, flush=True)
        lines.append(text)

    emit(f"bench_ik: backend={backend} devices={[str(d) for d in jax.devices()]}")
    emit(
        f"candidates: 3-finger grasps on a {2 * RADIUS * 100:.0f} cm sphere; {len(table)} assignments "
        f"({args.assignments}) x {len(starts)} starts = {per_cand} IK problems per candidate; chunk={chunk}"
    )

    # JAX IK: compile on one chunk, then time the whole batch.
    t0 = time.perf_counter()
    solve_batch(points[:chunk], normals[:chunk], table, starts, chunk=chunk, sdf=sdf)
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    sol = solve_batch(points, normals, table, starts, chunk=chunk, sdf=sdf)
    jax_s = time.perf_counter() - t0
    ok = (sol.dist.max(-1) <= POSITION_TOL_M) & (np.degrees(sol.angle.max(-1)) <= NORMAL_TOL_DEG)
    jax_contact_ok = ok.reshape(n_jax, -1).any(axis=1)

    # The same without the penetration penalty: the problem the CPU reference solves.
    solve_batch(points[:chunk], normals[:chunk], table, starts, chunk=chunk)
    t0 = time.perf_counter()
    plain = solve_batch(points, normals, table, starts, chunk=chunk)
    plain_s = time.perf_counter() - t0
    ok = (plain.dist.max(-1) <= POSITION_TOL_M) & (np.degrees(plain.angle.max(-1)) <= NORMAL_TOL_DEG)
    plain_ok = ok.reshape(n_jax, -1).any(axis=1)

    # Full check (IK + penetration), same candidates.
    check_grasps(sphere, points[:chunk], normals[:chunk], n_starts=args.starts, chunk=chunk)
    t0 = time.perf_counter()
    sols = check_grasps(sphere, points, normals, n_starts=args.starts, chunk=chunk)
    check_s = time.perf_counter() - t0
    feasible = np.array([s.feasible for s in sols])

    # CPU reference, one problem at a time (no penetration penalty: it solves the plain problem).
    t0 = time.perf_counter()
    cpu_ok = []
    for i in range(n_cpu):
        any_ok = False
        for row in table:
            for q0 in starts:
                r = solve_ik_cpu(points[i], normals[i], row, q0)
                any_ok |= bool(r.dist.max() <= POSITION_TOL_M and np.degrees(r.angle.max()) <= NORMAL_TOL_DEG)
        cpu_ok.append(any_ok)
    cpu_s = time.perf_counter() - t0

    emit()
    header = (
        f"{'method':<24}{'candidates':>11}{'IK problems':>13}{'seconds':>10}{'cand/s':>11}{'problems/s':>13}"
    )
    header += f"{'reachable':>11}"
    emit(header)
    emit("-" * len(header))

    def row(name, n, secs, frac):
        rate = n * per_cand / secs
        emit(f"{name:<24}{n:>11d}{n * per_cand:>13d}{secs:>10.3f}{n / secs:>11.1f}{rate:>13.0f}{frac:>11.2f}")

    row("jax IK, no penalty", n_jax, plain_s, plain_ok.mean())
    row("jax IK + penalty", n_jax, jax_s, jax_contact_ok.mean())
    row("jax check_grasps", n_jax, check_s, feasible.mean())
    row("cpu reference IK", n_cpu, cpu_s, float(np.mean(cpu_ok)))
    emit()
    emit(f"jax compile (first chunk, excluded above): {compile_s:.1f} s")
    speedup = (n_jax / plain_s) / (n_cpu / cpu_s)
    emit(f"speed-up, IK candidates/s, jax (no penalty) vs cpu reference: {speedup:.1f}x")
    emit(f"speed-up, full check vs cpu reference IK alone: {(n_jax / check_s) / (n_cpu / cpu_s):.1f}x")
    emit(
        "reachable = fraction with some assignment/start within 2 mm and 20 deg at all contacts "
        "(check_grasps row: feasible incl. the 2 mm penetration test)"
    )
    agree = np.mean(np.asarray(cpu_ok) == plain_ok[:n_cpu])
    emit(f"jax (no penalty) / cpu reachability agreement on the first {n_cpu} candidates: {agree:.2f}")
    emit("the penalty row keeps proximal/middle links out of the object, so it reaches fewer grasps")
    if args.out:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with open(args.out, "w") as fh:
            fh.write("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
