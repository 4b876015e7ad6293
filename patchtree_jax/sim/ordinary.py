"""The "ordinary" grasp of Fig. 6: a random feasible force-closure grasp on the same object.

The paper tests each object with its optimal grasp and an "arbitrarily picked" one. Here: sample
``n_samples`` vertex m-tuples uniformly (seeded; off the creases, as the planner's contacts are), keep
those in force closure (``grasp_quality``, same mu and rho as the planner), visit them in a random
order and return the first that the Shadow Hand can reach (``check_grasps``): a uniformly random
pick among the feasible force-closure grasps, reproducible from the seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from patchtree_jax.errors import SimulationError


@dataclass(frozen=True, eq=False)
class OrdinaryGrasp:
    """A random feasible force-closure grasp.

    Attributes:
        vertex: ``[m]`` mesh vertex indices; points, normals: ``[m, 3]`` object frame (m, unit).
        quality: Ferrari–Canny quality (torque / rho); hand: the ``HandSolution``.
        candidates_fc: force-closure samples found; checked: how many were tried on the hand.
    """

    vertex: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    quality: float
    hand: object
    candidates_fc: int
    checked: int


def ordinary_grasp(
    mesh,
    *,
    fingers: int = 3,
    mu: float = 0.5,
    seed: int = 0,
    n_samples: int = 2048,
    hand_batch: int | None = None,
    max_checked: int = 128,
    exclude_quality_above: float | None = None,
    exclude_creases: bool = True,
) -> OrdinaryGrasp:
    """Pick a random feasible force-closure grasp (see module docstring).

    Args:
        mesh: ``ObjectMesh``.
        fingers: m; mu: friction coefficient; seed: seeds the sampling and the order.
        n_samples: vertex tuples sampled.
        hand_batch: candidates per ``check_grasps`` call (default ``default_hand_batch()``, as the
            planner's: 4 on a CPU, 32 on a GPU; the pick does not depend on it).
        max_checked: give up after this many.
        exclude_quality_above: skip candidates whose quality exceeds this (e.g. the optimum's).
        exclude_creases: sample no crease vertex (``mesh.crease_vertex``), as the planner places no
            contact there (its normal is a mean of faces far apart); on a mesh without creases the
            draws are those of sampling every vertex.
    """
    from patchtree_jax.grasp import grasp_quality
    from patchtree_jax.hand import check_grasps
    from patchtree_jax.hand.check import default_hand_batch

    rng = np.random.default_rng(seed)
    n = mesh.n_vertices
    if n < fingers:
        raise SimulationError(f"the mesh has {n} vertices, fewer than {fingers} fingers")
    allowed = np.arange(n)
    if exclude_creases and mesh.crease_vertex is not None:
        allowed = np.flatnonzero(~np.asarray(mesh.crease_vertex, dtype=bool))
        if allowed.size < fingers:
            raise SimulationError(
                f"the mesh has {allowed.size} vertices off its creases, fewer than {fingers} fingers"
            )
    vertex = allowed[rng.integers(0, allowed.size, size=(n_samples, fingers))]
    distinct = np.all(np.diff(np.sort(vertex, axis=1), axis=1) > 0, axis=1)
    vertex = vertex[distinct]
    points = mesh.vertices[vertex]
    normals = mesh.vertex_normals[vertex]
    info = grasp_quality(points, normals, mu=mu, rho=float(mesh.rho), return_info=True)
    fc, quality = info.force_closure, info.quality  # an open bracket's quality: its lower bound
    fc = np.asarray(fc, dtype=bool)
    quality = np.asarray(quality, dtype=np.float64)
    keep = fc & np.isfinite(quality) & (quality > 0)
    if exclude_quality_above is not None:
        keep &= quality < exclude_quality_above
    order = rng.permutation(np.nonzero(keep)[0])[:max_checked]
    if len(order) == 0:
        raise SimulationError(f"no force-closure grasp among {len(vertex)} random vertex {fingers}-tuples")
    checked = 0
    if hand_batch is None:
        hand_batch = default_hand_batch()
    for start in range(0, len(order), hand_batch):
        rows = order[start : start + hand_batch]
        sols = check_grasps(mesh, points[rows], normals[rows], seed=seed)
        checked += len(rows)
        for row, sol in zip(rows, sols, strict=True):
            if sol.feasible:
                return OrdinaryGrasp(
                    vertex[row], points[row], normals[row], float(quality[row]), sol, int(keep.sum()), checked
                )
    raise SimulationError(f"none of {checked} random force-closure grasps is feasible for the Shadow Hand")
