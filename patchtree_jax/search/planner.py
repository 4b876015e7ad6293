"""``plan``: the best m-finger grasp of a mesh through its patch tree (paper Section V, end to end).

Stages, each timed: load the mesh, build the patch tree, search it (quick rejection,
Section V-B/C), evaluate every surviving leaf tuple on the innermost vertices of its
e-regions with the batched force-closure / Ferrari–Canny kernels (G0 = the best,
"continue until the stack is empty"), optionally filter candidates with the Shadow Hand
(best first, in batches), and improve G0 by local moves to G* (Section V-D).

Default thresholds (scale-aware, overridable, see :func:`auto_tree`): ``delta_g = pi/5``
(the paper's value for the mug, cup and screwdriver handle) and ``delta_tau = c rho``, rho
the mesh's radius of gyration (torques ``p x n`` have the object's length scale, so the
rule is invariant under scaling the object), with the smallest ``c`` of the ladder
0.5, 0.75, 1, 1.5, 2, 3, 5 that keeps the number of leaves t within a budget per finger
count (200 for m = 3, 80 for m = 4, 45 for m = 5: C(t, m) of about 1.3 M valid leaf tuples,
comparable to the paper's trees of 157-329 leaves for m = 3). Only if even ``c = 5`` exceeds
the budget is ``delta_g`` doubled (up to 8 pi/5). If no threshold on the icosahedron's ladders
fits, the same ladders are searched with the octahedron and then the tetrahedron (unless the caller
names the solid): a coarser solid cuts a patch's Gauss image into 8 or 4 children instead of 20, which
is what keeps objects with handles and rims (the mug, the cup) within the budget for m = 4 and 5.
A threshold given by the caller is kept as given and only the other one is searched. A tree still
over the budget is used as it is, with a warning that names the number of leaf tuples.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from patchtree_jax.errors import MeshError, ParameterError
from patchtree_jax.grasp.native import BACKENDS
from patchtree_jax.mesh.creases import CREASE_MARGIN_M
from patchtree_jax.mesh.object_mesh import fingerprint_mismatch, mesh_label
from patchtree_jax.plan_options import FEATURE_SCALE_M, check_devices, check_plan_params
from patchtree_jax.search.evaluate import QualityEvaluator, TopK, bounded_best, support_upper_bound
from patchtree_jax.search.frontier import FrontierSearch
from patchtree_jax.search.local_opt import local_optimise, vertex_neighbours
from patchtree_jax.search.rejection import QuickRejection

log = logging.getLogger("patchtree_jax.search")

DEFAULT_DELTA_G = math.pi / 5
DELTA_TAU_LADDER_PER_RHO = (0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 5.0)
DELTA_G_LADDER = (math.pi / 5, 2 * math.pi / 5, 4 * math.pi / 5, 8 * math.pi / 5)
LEAF_BUDGET = {3: 200, 4: 80, 5: 45}
SOLID_LADDER = ("icosahedron", "octahedron", "tetrahedron")  # finest first
MAX_LEAF_TUPLES = 10**10
"""Above this many leaf tuples C(t, m) ``plan`` refuses: the bunny's 2.2e7 took 3 minutes here."""


#: Seconds of XLA quality kernels on the CPU after which the planner suggests the fused C++ kernel.
SLOW_KERNEL_SECONDS = 60.0


def _hint_fused_kernel(kernel_used: str, kernel_seconds: float) -> None:
    """One warning when the XLA kernels ran long on the CPU and a C++ compiler could run the fused build
    of the same algorithm (``kernel="c"``: 34 to 64x faster there in one run, same bracket and tolerance)."""
    if kernel_used != "jax" or kernel_seconds < SLOW_KERNEL_SECONDS:
        return
    import jax

    from patchtree_jax.grasp.native import compiler_available

    if jax.default_backend() != "cpu" or not compiler_available():
        return
    log.warning(
        "the XLA quality kernels took %.0f s on the CPU; kernel='c' (--kernel c), the fused C++ build of the "
        "same algorithm with the same certified bracket, ran 34 to 64x faster in BENCHMARKS.md",
        kernel_seconds,
    )


@contextlib.contextmanager
def _each_warning_once(logger: logging.Logger) -> Iterator[None]:
    """Drops records of ``logger`` whose message it has already passed within the block: the ladder of
    ``auto_tree`` builds the same mesh's tree several times, and a warning about the mesh (a crease
    margin that leaves no vertex, say) would come once per build."""
    seen: set[str] = set()

    def first_time(record: logging.LogRecord) -> bool:
        message = record.getMessage()
        new = message not in seen
        seen.add(message)
        return new

    logger.addFilter(first_time)
    try:
        yield
    finally:
        logger.removeFilter(first_time)


def _leaf_budget(fingers: int, leaf_budget: int | None) -> int:
    """The leaf budget a plan aims at: the given one, else ``LEAF_BUDGET[fingers]``."""
    return int(leaf_budget if leaf_budget is not None else LEAF_BUDGET.get(int(fingers), 200))


def auto_tree(
    mesh,
    fingers: int,
    *,
    delta_g: float | None = None,
    delta_tau: float | None = None,
    solid: str | None = None,
    kappa_max: float | None = None,
    leaf_budget: int | None = None,
    exclude_creases: bool = True,
    crease_margin: float = CREASE_MARGIN_M,
    gauss_frame: str = "principal",
):
    """Build the patch tree with the default (or given) thresholds: ``(tree, delta_g, delta_tau)``.

    Missing thresholds are searched on the ladders ``DELTA_TAU_LADDER_PER_RHO x rho`` (finest first)
    and ``DELTA_G_LADDER`` for the finest tree with at most ``leaf_budget`` leaves (default
    ``LEAF_BUDGET[fingers]``). With ``solid=None`` the ladders are searched with each solid of
    ``SOLID_LADDER`` in turn (icosahedron first) until one fits; a given solid is kept. When none fits,
    the coarsest tree tried is returned (the tetrahedron's, or the given solid's, at the largest
    thresholds) and a warning names its leaf count and the C(t, m) leaf tuples the search faces; above
    ``MAX_LEAF_TUPLES`` of them a ``ParameterError`` says so instead. The solid used is in
    ``tree.params["solid"]``. ``exclude_creases`` (default True) keeps contacts off sharp edges and
    corners (and ``crease_margin`` metres around them), ``gauss_frame`` lays the solid (``build_tree``'s
    options of those names).
    """
    from patchtree_jax.tree import build_tree

    budget = _leaf_budget(fingers, leaf_budget)
    solids = SOLID_LADDER if solid is None else (solid,)
    g_ladder = (float(delta_g),) if delta_g is not None else DELTA_G_LADDER
    t_ladder = (
        (float(delta_tau),)
        if delta_tau is not None
        else tuple(c * float(mesh.rho) for c in DELTA_TAU_LADDER_PER_RHO)
    )

    def build(dg: float, i: int, sol: str):
        return build_tree(
            mesh,
            delta_g=dg,
            delta_tau=t_ladder[i],
            solid=sol,
            kappa_max=kappa_max,
            exclude_creases=exclude_creases,
            crease_margin=crease_margin,
            gauss_frame=gauss_frame,
        )

    with _each_warning_once(logging.getLogger("patchtree_jax.tree")):
        fitting, tree = _fitting_tree(build, solids, g_ladder, len(t_ladder), budget)
    if fitting is not None:
        tree, dg, i = fitting
        return tree, dg, t_ladder[i]
    name = mesh_label(mesh)
    t, m = tree.n_leaves, int(fingers)
    if math.comb(t, m) > MAX_LEAF_TUPLES:
        raise ParameterError(
            f"{name}: the coarsest patch tree tried has {t} leaves, and C({t}, {m}) = {math.comb(t, m):.3g} "
            f"leaf tuples are beyond any search (the leaf budget for {m} fingers is {budget}); a noisy scan "
            "needs a larger --feature-scale (e.g. 0.003 m), otherwise give --delta-g, --delta-tau or --solid "
            "coarser"
        )
    log.warning(
        "%s: the coarsest patch tree tried has %d leaves, over the budget of %d for %d fingers: the "
        "search faces C(%d, %d) = %.3g leaf tuples and may take long (give --delta-g, --delta-tau or "
        "--solid coarser, or plan with fewer fingers; a noisy scan may need --feature-scale 0.003)",
        name, t, budget, m, t, m, math.comb(t, m),
    )  # fmt: skip
    return tree, g_ladder[-1], t_ladder[-1]


def _fitting_tree(
    build: Callable[[float, int, str], Any],
    solids: Sequence[str],
    g_ladder: Sequence[float],
    n_tau: int,
    budget: int,
) -> tuple[tuple[Any, float, int] | None, Any]:
    """``auto_tree``'s ladder search: ``((tree, delta_g, delta_tau index) or None, the last tree built)``,
    the first fitting tree of ``solids`` x ``g_ladder`` at the finest of the ``n_tau`` torque thresholds
    that fits ``budget`` leaves (``build(delta_g, tau_index, solid)``)."""
    tree = None
    for sol in solids:
        for dg in g_ladder:
            # A smaller delta_tau only splits more (the torque stage splits every node the larger one
            # splits, and the normal stage does not depend on it), so the leaf count falls along the
            # ladder: build the coarsest first (if it is over budget, so is every finer one), then
            # bisect for the finest that fits. The same tree as trying the ladder finest first.
            tree = build(dg, n_tau - 1, sol)
            if tree.n_leaves > budget:
                continue
            lo, hi, best = 0, n_tau - 1, tree
            while lo < hi:
                mid = (lo + hi) // 2
                candidate = build(dg, mid, sol)
                if candidate.n_leaves <= budget:
                    hi, best = mid, candidate
                else:
                    lo = mid + 1
            return (best, dg, hi), tree
    return None, tree


OBJECT_FRAME_NOTE = (
    "point_in_file = point / scale + com_in_file (file units; the file's axes, no rotation); normals are "
    "the same in both frames. vertex indexes the repaired, refined mesh, not the file's vertices; where "
    "load_mesh refined the mesh (Loop subdivision, listed in repairs), its surface, and so the contacts, "
    "lie slightly off the file's own faces (inside them, for a convex file)"
)


def object_frame_json(mesh) -> dict[str, Any]:
    """How the object frame of ``mesh`` (an ObjectMesh: metres, origin at the centre of mass, the file's
    axes) maps back to the file it was loaded from: ``file`` (the path loaded, None for arrays; with
    ``asset``, the bundled object's name, where it is one), ``scale`` (file units to metres, as applied),
    ``com_in_file`` (the centre of mass in file units and axes) and ``note``; a point ``p`` (m) of the
    object frame is ``p / scale + com_in_file`` in the file."""
    scale = float(getattr(mesh, "scale", 1.0) or 1.0)
    com = np.asarray(mesh.com, dtype=np.float64)
    source = getattr(mesh, "source", None)
    frame: dict[str, Any] = {"file": None if source is None else str(source)}
    if source is not None:
        from patchtree_jax.mesh.assets import ASSET_NAMES, ASSETS_DIR

        path = Path(source)
        if path.suffix.lower() == ".ply" and path.stem in ASSET_NAMES and path.parent.resolve() == ASSETS_DIR:
            frame["asset"] = path.stem
    frame.update({"scale": scale, "com_in_file": [float(x) for x in com / scale], "note": OBJECT_FRAME_NOTE})
    return frame


def resolve_mesh_path(name_or_path: str | os.PathLike[str]) -> Path:
    """A bundled asset name (``pebble``) or a path to a mesh file."""
    p = Path(name_or_path)
    if p.exists():
        return p
    from patchtree_jax.mesh import ASSET_NAMES, asset_path

    if str(name_or_path) in ASSET_NAMES:
        return asset_path(str(name_or_path))
    raise MeshError(
        f"no such file, and not a bundled asset name ({', '.join(ASSET_NAMES)})", str(name_or_path)
    )


@dataclass(frozen=True, eq=False)
class PlanResult:
    """The planned grasp and the search statistics.

    Attributes:
        n_leaves: t, leaves (e-regions) of the tree.
        tuples_total: C(t, m), the valid leaf m-tuples with distinct leaves (Section V-B's brute force).
        tuples_tested: surviving leaf tuples that reached the force-closure test.
        fraction_tested: tuples_tested / tuples_total (the paper's "triples evaluated", Fig. 5(a)).
        tuples_force_closure: tested tuples that are force closure; ``None`` unless counted
            (``plan(count_force_closure=True)``, or a custom evaluator, which decides every tuple).
        quality_g0, quality_gstar: d(G0), d(G*) (newtons per unit total normal force, torque / rho):
            the certified lower ends of their brackets.
        bracket_g0, bracket_gstar: ``(upper, converged)`` of those brackets, ``lower <= d <= upper``.
            The quality kernel's; where it left one open (well-balanced grasps, whose h(u) is nearly
            flat around its minimum, can outgrow its 64 support points and its facet capacity), closed
            further in float64 without capacities (``grasp.refine.refine_bracket``, a few seconds at most).
            ``converged`` False where it is still wider than the tolerance; ``None`` with a custom
            evaluator or no grasp. If G0's refined lower end beats G*'s, G* is G0
            (``optimisation["g0_kept_after_refinement"]``).
        optimisation: the local moves' ``rounds``, ``moves`` and kernel ``evaluations``, and
            ``g0_kept_after_refinement``.
        contact_vertex ``[m]``, contact_point ``[m, 3]`` (m), contact_normal ``[m, 3]`` (unit outward),
        contact_leaf ``[m]``: G*; g0_vertex ``[m]``: G0 (innermost vertices of its e-regions).
        hand: HandSolution of G* (hand="shadow"), else None.
        timings: seconds per stage (load, tree, search, kernels, hand, optimise, total).
        kernel_evaluations: grasps that went through a force-closure or quality kernel (search and
            local moves); tuples decided by the certified bound alone are not counted.
    """

    n_leaves: int
    tuples_total: int
    tuples_tested: int
    fraction_tested: float
    tuples_force_closure: int | None
    quality_g0: float
    quality_gstar: float
    rho: float
    mu: float
    fingers: int
    contact_vertex: np.ndarray
    contact_point: np.ndarray
    contact_normal: np.ndarray
    contact_leaf: np.ndarray
    g0_vertex: np.ndarray
    hand: Any
    timings: dict[str, float]
    mesh: Any = field(repr=False)
    tree: Any = field(repr=False)
    params: dict[str, Any] = field(default_factory=dict)
    optimisation: dict[str, Any] = field(default_factory=dict)
    kernel_evaluations: int = 0
    bracket_g0: tuple[float, bool] | None = None
    bracket_gstar: tuple[float, bool] | None = None
    found: bool = True  # a grasp is returned (with hand="shadow": one the hand reaches)
    force_closure_found: bool | None = None  # force-closure grasps were found (before the hand); None: found

    def to_json(self) -> dict[str, Any]:
        """The DESIGN.md fields of ``patchtree plan --json``, and ``object_frame``.

        Each contact: ``vertex``, the index of a vertex of the repaired, refined mesh the plan ran on
        (``ObjectMesh.vertices``; not the file's vertex numbering: repair and refinement renumber and
        add vertices); ``point`` (m, object frame: origin at the centre of mass, the file's axes),
        ``normal`` (unit, outward; the same in the file's axes), ``leaf``; and ``point_in_file``, the
        point in the file's own coordinates and units. ``object_frame`` says how the two frames relate
        (:func:`object_frame_json`).
        """
        frame = object_frame_json(self.mesh)
        scale, com_in_file = frame["scale"], np.asarray(frame["com_in_file"], dtype=np.float64)
        contacts = [
            {
                "vertex": int(v),
                "point": [float(x) for x in p],
                "normal": [float(x) for x in n],
                "leaf": int(leaf),
                "point_in_file": [float(x) for x in np.asarray(p, dtype=np.float64) / scale + com_in_file],
            }
            for v, p, n, leaf in zip(
                self.contact_vertex, self.contact_point, self.contact_normal, self.contact_leaf, strict=True
            )
        ]
        return {
            "n_leaves": int(self.n_leaves),
            "tuples_total": int(self.tuples_total),
            "tuples_tested": int(self.tuples_tested),
            "fraction_tested": float(self.fraction_tested),
            "tuples_force_closure": None
            if self.tuples_force_closure is None
            else int(self.tuples_force_closure),
            "force_closure_found": bool(
                self.found if self.force_closure_found is None else self.force_closure_found
            ),
            "grasp_found": bool(self.found),
            "quality_g0": float(self.quality_g0),
            "quality_gstar": float(self.quality_gstar),
            "quality_g0_upper": None if self.bracket_g0 is None else float(self.bracket_g0[0]),
            "quality_g0_converged": None if self.bracket_g0 is None else bool(self.bracket_g0[1]),
            "quality_gstar_upper": None if self.bracket_gstar is None else float(self.bracket_gstar[0]),
            "quality_gstar_converged": None if self.bracket_gstar is None else bool(self.bracket_gstar[1]),
            "rho": float(self.rho),
            "mu": float(self.mu),
            "fingers": int(self.fingers),
            "contacts": contacts,
            "object_frame": frame,
            "g0_vertices": [int(v) for v in self.g0_vertex],
            "hand": None if self.hand is None else self.hand.to_json(),
            "kernel_evaluations": int(self.kernel_evaluations),
            "optimisation": dict(self.optimisation),
            "params": dict(self.params),
            "timings": {k: float(v) for k, v in self.timings.items()},
        }


class _Counted:
    """Wraps an evaluator: counts rows and times calls (the kernels' own counters when present)."""

    def __init__(self, inner):
        self.inner = inner
        self.evaluations = 0
        self.seconds = 0.0
        self.batch = int(getattr(inner, "batch", 4096))

    @property
    def force_closure_evaluations(self) -> int:
        return int(getattr(self.inner, "force_closure_evaluations", self.evaluations))

    @property
    def quality_evaluations(self) -> int:
        return int(getattr(self.inner, "quality_evaluations", self.evaluations))

    def quality(self, points: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Like calling it, but in one kernel pass (the quality kernel certifies force closure too)
        when the inner evaluator has ``quality_only``."""
        return self(points, normals, one_pass=True)

    def __call__(
        self, points: np.ndarray, normals: np.ndarray, one_pass: bool = False
    ) -> tuple[np.ndarray, np.ndarray]:
        t0 = time.perf_counter()
        if one_pass and hasattr(self.inner, "quality_only"):
            fc, q = self.inner.quality_only(points, normals)
        else:
            fc, q = self.inner(points, normals)
        self.seconds += time.perf_counter() - t0
        self.evaluations += int(np.asarray(points).shape[0])
        fc = np.asarray(fc, dtype=bool)
        q = np.asarray(q, dtype=np.float64)
        return fc, np.where(fc & np.isfinite(q), q, 0.0)


def plan(
    mesh_or_path,
    *,
    fingers: int = 3,
    mu: float = 0.5,
    hand: str = "shadow",
    delta_g: float | None = None,
    delta_tau: float | None = None,
    solid: str | None = None,
    kappa_max: float | None = None,
    exclude_creases: bool = True,
    crease_margin: float = CREASE_MARGIN_M,
    gauss_frame: str = "principal",
    cone: str | int = "exact",
    seed: int = 0,
    progress: bool = False,
    tree=None,
    scale: float | None = None,
    feature_scale: float | None = FEATURE_SCALE_M,
    refine: str | int | float | bool | None = "auto",
    rejection: str = "paper",
    batch_size: int = 4096,
    hand_candidates: int = 256,
    hand_batch: int | None = None,
    max_evaluations: int | None = None,
    leaf_budget: int | None = None,
    evaluator=None,
    bound: bool = True,
    count_force_closure: bool = False,
    kernel: str = "jax",
    devices: int | None = None,
) -> PlanResult:
    """Plan the best m-finger grasp of a mesh (paper Section V).

    Args:
        mesh_or_path: an ObjectMesh, a mesh file path, or a bundled asset name.
        fingers: m in {3, 4, 5}. mu: friction coefficient (default 0.5).
        hand: "shadow" (default, as ``patchtree plan``: the best grasp the Shadow Hand reaches, by batched
            IK) or "none" (the best force-closure grasp, no hand).
        delta_g, delta_tau: tree thresholds (sr of total Gaussian curvature, metres of torque
            variation); defaults searched by :func:`auto_tree`. solid: the Platonic solid of the
            Gauss-map stage (default None: the icosahedron, or a coarser one where the icosahedron's
            trees exceed the leaf budget, see :func:`auto_tree`). kappa_max: passed to ``build_tree``.
        exclude_creases: no contact on the mesh's sharp edges and corners (``mesh.crease_vertex``), where
            the vertex normal is an average of faces far apart (default True; ignored with ``tree``,
            which has its own, in ``tree.params``). crease_margin (m) and gauss_frame: ``build_tree``'s
            options (default: no contact within 2 mm of a crease; the solid in the principal frame).
        leaf_budget: largest number of leaves the default thresholds aim at (see :func:`auto_tree`).
        evaluator: ``(points [B,m,3], normals [B,m,3]) -> (force_closure [B], quality [B])`` replacing the
            JAX kernels (default :class:`QualityEvaluator` with ``mu``, the mesh's ``rho`` and ``cone``).
        bound: with the default kernels, run the quality kernel on the surviving tuples only in
            decreasing order of the certified upper bound :func:`support_upper_bound` and stop once no
            remaining tuple can enter the best ``k``: the same G0 as evaluating every tuple, with far
            fewer kernel calls (a bound <= 0 already proves a tuple is not force closure).
        count_force_closure: also run the sign-only force-closure kernel on every surviving tuple, to
            report ``tuples_force_closure`` (costs one kernel pass over all of them; G0 is the same).
        kernel: backend of the default evaluator's quality kernels: "jax" (XLA, default), "c" (the fused
            per-grasp C++ build, compiled at first use) or "cuda" (the same on an NVIDIA GPU via CuPy).
        devices: JAX devices the default evaluator's XLA kernel batches are split over (``grasp_quality``'s
            option; None: one; kernel "jax" only; the result does not depend on it).
        cone: "exact" circular friction cones or an edge count.
        seed: seeds the local optimisation's finger order (and the hand's IK starts).
        progress: tqdm bars on stderr during the search and the quality pass in bound order.
        tree: a prebuilt PatchTree of this mesh (skips the tree stage).
        scale, feature_scale, refine: passed to ``load_mesh`` when a path is given.
        rejection: quick test: "paper" (default), "friction" (conservative, friction-aware) or "none".
        batch_size: kernel batch size. hand_candidates / hand_batch: how many best force-closure
            candidates are kept for the hand, and how many are checked per IK batch (default
            ``hand.check.default_hand_batch()``: 4 on a CPU, 32 on a GPU).
        max_evaluations: stop evaluating after this many surviving tuples (None: all; the result then
            says ``truncated`` in ``params``).

    Returns:
        :class:`PlanResult`.
    """
    check_plan_params(fingers, mu, hand, cone)
    if kernel not in BACKENDS:
        raise ParameterError(f"kernel must be one of {', '.join(BACKENDS)} (got {kernel!r})")
    check_devices(devices, kernel)
    if devices is not None:
        from patchtree_jax.grasp.quality import check_device_count

        check_device_count(devices)
    if rejection not in ("paper", "friction", "none"):
        raise ParameterError(f'rejection must be "paper", "friction" or "none" (got {rejection!r})')
    for name, value, least in (("batch_size", batch_size, 1), ("hand_candidates", hand_candidates, 1),
                               ("hand_batch", hand_batch, 1), ("leaf_budget", leaf_budget, int(fingers)),
                               ("max_evaluations", max_evaluations, 1), ("seed", seed, 0)):  # fmt: skip
        if value is not None and (isinstance(value, bool) or not isinstance(value, int | np.integer)
                                  or value < least):  # fmt: skip
            raise ParameterError(f"{name} must be an integer >= {least} (got {value!r})")
    fingers = int(fingers)
    timings: dict[str, float] = {}
    t_start = time.perf_counter()

    t0 = time.perf_counter()
    from patchtree_jax.mesh import ObjectMesh, load_mesh

    if isinstance(mesh_or_path, ObjectMesh):
        mesh = mesh_or_path
    elif not isinstance(mesh_or_path, str | os.PathLike):
        raise ParameterError(
            f"plan takes an ObjectMesh, a mesh file path or a bundled asset name, not a "
            f"{type(mesh_or_path).__name__} (arrays: ObjectMesh.from_arrays(vertices, faces))"
        )
    else:
        mesh = load_mesh(
            resolve_mesh_path(mesh_or_path), scale=scale, feature_scale=feature_scale, refine=refine
        )
    timings["load"] = time.perf_counter() - t0
    from patchtree_jax.mesh.repair import face_components

    bodies = int(face_components(mesh.faces, mesh.n_vertices).max()) + 1
    if bodies > 1:
        log.warning(
            "%s: %d separate bodies, planned as one rigid object (contacts may fall on different bodies)",
            mesh_label(mesh), bodies,
        )  # fmt: skip

    for name, value in (("delta_g", delta_g), ("delta_tau", delta_tau)):
        if value is not None and not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise ParameterError(f"{name} must be a positive number (got {value!r})")

    t0 = time.perf_counter()
    if tree is None:
        tree, delta_g, delta_tau = auto_tree(
            mesh, fingers, delta_g=delta_g, delta_tau=delta_tau, solid=solid, kappa_max=kappa_max,
            leaf_budget=leaf_budget, exclude_creases=exclude_creases, crease_margin=crease_margin,
            gauss_frame=gauss_frame,
        )  # fmt: skip
    else:
        n_tree = len(np.asarray(tree.leaf_of_vertex))
        if n_tree != mesh.n_vertices:
            raise ParameterError(
                f"the tree was built on a mesh of {n_tree} vertices, and this mesh has {mesh.n_vertices}"
            )
        recorded = getattr(tree, "params", {}).get("mesh_fingerprint")  # trees of older versions: none
        why = None if recorded is None else fingerprint_mismatch(recorded, mesh)
        if why is not None:
            raise ParameterError(f"the tree was built on another mesh than {mesh_label(mesh)}: {why}")
        delta_g = tree.params.get("delta_g", delta_g) if hasattr(tree, "params") else delta_g
        delta_tau = tree.params.get("delta_tau", delta_tau) if hasattr(tree, "params") else delta_tau
    timings["tree"] = time.perf_counter() - t0

    leaves = np.asarray(tree.leaves, dtype=np.int64)
    t = int(leaves.size)
    innermost = np.asarray(tree.innermost_vertex, dtype=np.int64)
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    normals = np.asarray(mesh.vertex_normals, dtype=np.float64)
    kernel_used = kernel if evaluator is None else "custom"  # recorded in params
    if evaluator is None:
        evaluator = QualityEvaluator(
            mu=float(mu),
            rho=float(mesh.rho),
            cone=cone,
            batch=int(batch_size),
            backend=kernel,
            devices=devices,
        )
    evaluator = _Counted(evaluator)
    bounded = (
        bool(bound)
        and hasattr(evaluator.inner, "force_closure_only")
        and hasattr(evaluator.inner, "quality_only")
    )
    counted = count_force_closure or not bounded

    def search_pass(mode: str) -> dict:
        """One stack search with the quick test ``mode`` and the kernels on the tuples that survive."""
        keep = TopK(1 if hand == "none" else int(hand_candidates), fingers)

        rej = QuickRejection(tree, mode=mode, mu=float(mu))
        bar = None
        shown = [-math.inf]  # the first call shows it at once

        def rejects(tuples: np.ndarray) -> np.ndarray:
            """The quick test, with the elements it has tested on the bar (the search can test for minutes
            between two leaf tuples, with nothing else on the bar to show that it is working)."""
            out = rej.rejects(tuples)
            if bar is not None and time.perf_counter() - shown[0] > 0.5:
                shown[0] = time.perf_counter()
                bar.set_postfix(quick_tested=rej.n_tested)
            return out

        search = FrontierSearch(tree, fingers, rejects)
        if progress:
            from tqdm import tqdm

            bar = tqdm(desc="tuples evaluated", unit="tuple", leave=False, dynamic_ncols=True)
        tested = n_fc = 0
        truncated = False
        t0 = time.perf_counter()
        outer_s0, inner_s0 = evaluator.seconds, float(getattr(evaluator.inner, "seconds", 0.0))
        buffer: list[np.ndarray] = []
        buffered = 0
        offered_rows: list[np.ndarray] = []

        def flush() -> None:
            nonlocal tested, n_fc, buffered
            if not buffer:
                return
            rows = np.concatenate(buffer)
            buffer.clear()
            buffered = 0
            vid = innermost[rows]
            if bounded and count_force_closure:  # force closure now, the quality later in bound order
                fc = evaluator.inner.force_closure_only(vertices[vid], normals[vid])
                offered_rows.append(vid[fc])
                n_fc += int(fc.sum())
            elif bounded:  # everything later, in bound order
                offered_rows.append(vid)
            else:
                fc, q = evaluator(vertices[vid], normals[vid])
                keep.update(vid, q, fc)
                n_fc += int(fc.sum())
            tested += rows.shape[0]
            if bar is not None:
                bar.update(rows.shape[0])

        for chunk in search.leaf_tuples():
            if max_evaluations is not None and tested + buffered + chunk.shape[0] > max_evaluations:
                chunk = chunk[: max(0, max_evaluations - tested - buffered)]
                truncated = True
            buffer.append(chunk)
            buffered += chunk.shape[0]
            if buffered >= evaluator.batch:
                flush()
            if truncated:
                break
        flush()
        if bar is not None:
            bar.close()
        skipped_by_bound = 0
        kernel_rows = tested if (bounded and count_force_closure) else 0  # rows of the force-closure pass
        if bounded and offered_rows:
            # Ferrari–Canny only where it can matter (same best k as evaluating every force-closure grasp)
            offered = np.concatenate(offered_rows)
            skipped_by_bound = bounded_best(
                offered,
                vertices,
                normals,
                evaluator.inner,
                keep,
                mu=float(mu),
                rho=float(mesh.rho),
                progress=progress,
            )
            kernel_rows += offered.shape[0] - skipped_by_bound
        elapsed = time.perf_counter() - t0
        kernel_s = (
            (float(getattr(evaluator.inner, "seconds", 0.0)) - inner_s0)
            if bounded
            else (evaluator.seconds - outer_s0)
        )
        return {
            "kernel_s": kernel_s,
            "search_s": elapsed - kernel_s,
            "keep": keep,
            "tested": tested,
            "n_fc": n_fc,
            "truncated": truncated,
            "skipped_by_bound": skipped_by_bound,
            "kernel_rows": kernel_rows,
            "search": search,
        }

    # The paper's quick test ignores friction, so it can prune every force-closure tuple (a box, whose
    # flat faces each have one normal, when its edges are excluded): then the friction-aware test, which
    # never prunes one, is run instead.
    modes = [rejection] + (["friction"] if rejection == "paper" else [])
    timings["search"] = timings["kernels"] = 0.0
    kernel_rows = 0  # every pass's rows count, as evaluator.evaluations counts every pass's calls
    for rejection_used in modes:
        passed = search_pass(rejection_used)
        timings["search"] += passed["search_s"]
        timings["kernels"] += passed["kernel_s"]
        kernel_rows += passed["kernel_rows"]
        if passed["keep"].best_first()[0].shape[0] or passed["truncated"]:
            break
        if rejection_used != modes[-1]:
            log.warning(
                "%s: the paper's quick test (which ignores friction) left no force-closure grasp; "
                "searching again with the friction-aware test (--rejection friction)",
                mesh_label(mesh),
            )
    keep, tested, n_fc, truncated = (passed[k] for k in ("keep", "tested", "n_fc", "truncated"))
    skipped_by_bound, search = passed["skipped_by_bound"], passed["search"]
    _hint_fused_kernel(kernel_used, timings["kernels"])

    region = np.asarray(tree.leaf_of_vertex, dtype=np.int64)
    cand_rows, cand_q = keep.best_first()
    force_closure_found = cand_rows.shape[0] > 0
    if cand_rows.shape[0] == 0:
        log.warning(
            "%s: no force-closure grasp among the %d leaf tuples tested (mu = %g, %d fingers)",
            mesh_label(mesh), int(tested), float(mu), fingers,
        )  # fmt: skip
    hand_solution = None
    timings["hand"] = 0.0
    check = None
    if hand == "shadow":
        from patchtree_jax.hand import check_grasps
        from patchtree_jax.hand.check import default_hand_batch, within_reach

        def check(vid_rows: np.ndarray, show: bool = False) -> list:
            return check_grasps(mesh, vertices[vid_rows], normals[vid_rows], seed=seed, progress=show)

        t0 = time.perf_counter()
        reach = within_reach(vertices[cand_rows])
        if cand_rows.shape[0] and not reach.any():
            log.warning(
                "%s: the contacts of all %d candidate grasps are farther apart than the Shadow Hand's "
                "fingertips can be: no grasp is within its reach",
                mesh_label(mesh), cand_rows.shape[0],
            )  # fmt: skip
        cand_rows, cand_q = cand_rows[reach], cand_q[reach]  # out of reach: infeasible without IK
        offered = cand_rows.shape[0]
        chosen = None
        if hand_batch is None:
            hand_batch = default_hand_batch()
        from tqdm import tqdm

        with tqdm(total=offered, desc="hand IK, best first", unit="grasp", disable=not progress) as bar:
            for s in range(0, offered, int(hand_batch)):
                sols = check(cand_rows[s : s + int(hand_batch)])
                bar.update(len(sols))
                for r, sol in enumerate(sols):
                    if sol.feasible:
                        chosen = s + r
                        hand_solution = sol
                        break
                if chosen is not None:  # the rest are not tried: the bar stops short, and says why
                    bar.set_postfix_str(f"feasible: candidate {chosen + 1}", refresh=True)
                    break
        timings["hand"] = time.perf_counter() - t0
        if chosen is None and offered:
            log.warning(
                "%s: none of the %d best force-closure grasps is feasible on the Shadow Hand (try more "
                "--hand-candidates, or --hand none for the grasp alone)",
                mesh_label(mesh), offered,
            )  # fmt: skip
        cand_rows = cand_rows[chosen : chosen + 1] if chosen is not None else cand_rows[:0]
        cand_q = cand_q[chosen : chosen + 1] if chosen is not None else cand_q[:0]

    found = cand_rows.shape[0] > 0
    t0 = time.perf_counter()
    hand_time = [0.0]
    bracket_g0 = bracket_gstar = None
    if found:
        g0 = cand_rows[0]
        q0 = float(cand_q[0])

        def evaluate_vertices(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return evaluator.quality(vertices[rows], normals[rows])

        def upper_bound(rows: np.ndarray) -> np.ndarray:
            return support_upper_bound(rows, vertices, normals, mu=float(mu), rho=float(mesh.rho))

        def feasible(rows: np.ndarray) -> list:
            h0 = time.perf_counter()
            out = check(rows)
            hand_time[0] += time.perf_counter() - h0
            return out

        opt = local_optimise(
            g0,
            q0,
            region_of_vertex=region,
            neighbours=vertex_neighbours(mesh.faces, mesh.n_vertices),
            evaluate=evaluate_vertices,
            seed=seed,
            feasible=feasible if check is not None else None,
            start_hand=hand_solution,
            upper_bound=upper_bound if bounded else None,
        )
        g0_hand = hand_solution
        gstar, qstar = opt.vertices, opt.quality
        hand_solution = opt.hand
        optimisation = {"rounds": opt.rounds, "moves": opt.moves, "evaluations": opt.evaluations,
                        "g0_kept_after_refinement": False}  # fmt: skip
        if hasattr(evaluator.inner, "bracket"):  # the brackets of the two grasps reported
            rows = np.stack([g0, gstar])
            # Where the kernel's bracket stayed open (its capacities, on well-balanced grasps), it is
            # closed further in float64 (grasp.refine): its lower end is the quality reported.
            lower, upper, converged = evaluator.inner.bracket(vertices[rows], normals[rows], refine_open=True)
            q0, qstar = max(q0, float(lower[0])), max(qstar, float(lower[1]))
            if q0 > qstar:  # the refined G0 beats the grasp the local moves ranked above it
                log.info("%s: G0's refined bracket is above G*'s: G* is G0", mesh_label(mesh))
                gstar, qstar, hand_solution = g0, q0, g0_hand
                optimisation["g0_kept_after_refinement"] = True
                lower, upper, converged = lower[[0, 0]], upper[[0, 0]], converged[[0, 0]]
            bracket_g0, bracket_gstar = ((float(u), bool(c)) for u, c in zip(upper, converged, strict=True))
    else:
        g0 = gstar = np.zeros(0, dtype=np.int64)
        q0 = qstar = 0.0
        optimisation = {"rounds": 0, "moves": 0, "evaluations": 0, "g0_kept_after_refinement": False}
    timings["optimise"] = time.perf_counter() - t0 - hand_time[0]
    timings["hand"] += hand_time[0]
    timings["total"] = time.perf_counter() - t_start

    total = math.comb(t, fingers)
    built = getattr(tree, "params", None)  # what the tree was built with; a custom tree may not say
    if built is None:
        built = {"solid": solid, "exclude_creases": exclude_creases}
    return PlanResult(
        n_leaves=t,
        tuples_total=total,
        tuples_tested=int(tested),
        fraction_tested=float(tested / total) if total else 0.0,
        tuples_force_closure=int(n_fc) if counted else None,
        quality_g0=q0,
        quality_gstar=qstar,
        rho=float(mesh.rho),
        mu=float(mu),
        fingers=fingers,
        contact_vertex=gstar,
        contact_point=vertices[gstar],
        contact_normal=normals[gstar],
        contact_leaf=region[gstar],
        g0_vertex=g0,
        hand=hand_solution,
        timings=timings,
        mesh=mesh,
        tree=tree,
        params={
            "delta_g": delta_g,
            "delta_tau": delta_tau,
            "solid": built.get("solid", solid),
            "kappa_max": kappa_max,
            "exclude_creases": bool(built.get("exclude_creases", False)),
            "crease_margin": float(built.get("crease_margin", 0.0)),  # trees of older versions: 0, file
            "gauss_frame": str(built.get("gauss_frame", "file")),
            "cone": cone,
            "seed": int(seed),
            "rejection": rejection_used,
            "rejection_requested": rejection,
            "hand": hand,
            "hand_candidates": int(hand_candidates) if hand == "shadow" else None,
            "leaf_budget": _leaf_budget(fingers, leaf_budget),
            "max_evaluations": max_evaluations,
            "kernel": kernel_used,
            "truncated": truncated,
            "force_closure_evaluations": int(evaluator.force_closure_evaluations),
            "quality_evaluations": int(evaluator.quality_evaluations),
            "quality_skipped_by_bound": skipped_by_bound,
            "tree_height": int(getattr(tree, "height", 0)),
            "search_elements_tested": int(search.n_elements),
        },
        optimisation=optimisation,
        kernel_evaluations=int(evaluator.evaluations + kernel_rows),
        bracket_g0=bracket_g0,
        bracket_gstar=bracket_gstar,
        found=found,
        force_closure_found=bool(force_closure_found),
    )
