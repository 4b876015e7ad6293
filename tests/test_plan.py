"""The planner end to end: against brute force and random sampling, local moves, determinism, JSON, CLI.

Most tests use an independent float64 reference evaluator (SciPy Qhull convex hull of the linearised
primitive wrenches, Ferrari–Canny as the least facet offset) in place of the JAX kernels, so that they
are fast; the kernel path is exercised by the tests marked slow.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import trimesh
from conftest import requires_cxx
from scipy.spatial import ConvexHull, QhullError

from patchtree_jax.cli import main
from patchtree_jax.errors import ParameterError
from patchtree_jax.mesh import ObjectMesh
from patchtree_jax.search import (
    QualityEvaluator,
    auto_tree,
    brute_force_best,
    local_optimise,
    plan,
    random_vertex_sampling,
    vertex_neighbours,
)
from patchtree_jax.tree import PatchTree, build_tree


class QhullQuality:
    """Reference (float64, SciPy Qhull): wrenches (f, p x f / rho) of k cone edges per contact; force
    closure iff the origin is strictly inside their convex hull; quality = least facet distance."""

    def __init__(self, mu: float, rho: float, edges: int = 4):
        self.mu, self.rho, self.edges = mu, rho, edges
        self.calls = 0

    def wrenches(self, p: np.ndarray, n: np.ndarray) -> np.ndarray:
        th = 2 * np.pi * np.arange(self.edges) / self.edges
        out = []
        for pi, ni in zip(p, n, strict=True):
            ni = ni / np.linalg.norm(ni)
            a = np.array([0.0, 1, 0]) if abs(ni[0]) >= 0.9 else np.array([1.0, 0, 0])
            s = np.cross(ni, a)
            s /= np.linalg.norm(s)
            t = np.cross(ni, s)
            f = ni + self.mu * (np.cos(th)[:, None] * s + np.sin(th)[:, None] * t)
            out.append(np.concatenate([f, np.cross(pi, f) / self.rho], axis=1))
        return np.concatenate(out)

    def __call__(self, points: np.ndarray, normals: np.ndarray):
        b = points.shape[0]
        fc = np.zeros(b, bool)
        q = np.zeros(b)
        for i in range(b):
            try:
                hull = ConvexHull(self.wrenches(points[i], normals[i]))
            except QhullError:
                continue
            offsets = -hull.equations[:, -1]  # a.x + c <= 0 inside; distance of 0 to facet = -c
            if offsets.min() > 1e-9:
                fc[i], q[i] = True, offsets.min()
        self.calls += b
        return fc, q


@pytest.fixture(scope="module")
def small_mesh() -> ObjectMesh:
    s = trimesh.creation.icosphere(subdivisions=2)
    return ObjectMesh.from_arrays(s.vertices * np.array([0.05, 0.035, 0.025]), s.faces)


@pytest.fixture(scope="module")
def small_tree(small_mesh):
    tree, _, _ = auto_tree(small_mesh, 3, leaf_budget=30)
    return tree


@pytest.fixture(scope="module")
def small_plan(small_mesh, small_tree):
    ev = QhullQuality(0.5, small_mesh.rho)
    return plan(small_mesh, fingers=3, tree=small_tree, evaluator=ev, hand="none"), ev


def test_plan_refuses_a_tree_of_another_mesh(small_tree):
    other = trimesh.creation.icosphere(subdivisions=1)
    mesh = ObjectMesh.from_arrays(other.vertices * 0.04, other.faces)
    with pytest.raises(ParameterError, match="tree was built on a mesh of"):
        plan(mesh, fingers=3, tree=small_tree, hand="none")


def test_no_force_closure_grasp_is_said(caplog):
    # An open spherical cap of half-angle 50 deg: every normal is within 50 deg of -z, and with mu = 0.5
    # (cone half-angle 26.6 deg) every friction cone lies in the half-space z < 0: no force closure.
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=0.04)
    centres = sphere.vertices[sphere.faces].mean(axis=1)
    cap = sphere.submesh([np.flatnonzero(centres[:, 2] < -0.04 * np.cos(np.radians(50)))], append=True)
    mesh = ObjectMesh.from_arrays(cap.vertices, cap.faces)
    with caplog.at_level("WARNING", logger="patchtree_jax.search"):
        result = plan(mesh, fingers=3, mu=0.5, hand="none", evaluator=QhullQuality(0.5, mesh.rho))
    assert result.quality_gstar == 0 and len(result.contact_point) == 0
    assert any("no force-closure grasp among" in r.getMessage() for r in caplog.records)


def test_kernel_evaluations_count_both_passes_of_the_quick_test_fallback(small_mesh, small_tree, caplog):
    # An evaluator whose quality kernel never finds force closure: the paper's pass offers it tuples and
    # keeps none, so the friction-aware pass runs too; every row either pass sent to a kernel counts.
    class NeverForceClosure(QualityEvaluator):
        rows_seen: int = 0

        def quality_only(self, points, normals):
            self.rows_seen += points.shape[0]
            return np.zeros(points.shape[0], bool), np.zeros(points.shape[0])

    ev = NeverForceClosure(mu=0.5, rho=small_mesh.rho)
    with caplog.at_level("WARNING", logger="patchtree_jax.search"):
        res = plan(small_mesh, fingers=3, tree=small_tree, evaluator=ev, hand="none", rejection="paper")
    assert any("searching again with the friction-aware test" in r.getMessage() for r in caplog.records)
    assert res.params["rejection"] == "friction" and res.quality_gstar == 0
    assert ev.rows_seen > res.tuples_tested  # the first pass's rows are among them
    assert res.kernel_evaluations == ev.rows_seen


def test_plan_finds_within_one_percent_of_brute_force(small_mesh, small_tree, small_plan):
    result, _ = small_plan
    brute = brute_force_best(small_tree, small_mesh, 3, QhullQuality(0.5, small_mesh.rho))
    print(f"t={result.n_leaves} tested={result.tuples_tested}/{result.tuples_total} "
          f"G0={result.quality_g0:.4f} G*={result.quality_gstar:.4f} brute={brute.quality:.4f}")  # fmt: skip
    assert brute.evaluations == math.comb(small_tree.n_leaves, 3) == result.tuples_total
    assert result.tuples_tested < result.tuples_total
    assert result.quality_gstar >= 0.99 * brute.quality


def test_plan_beats_random_sampling_at_equal_budget(small_mesh, small_plan):
    result, _ = small_plan
    budget = result.kernel_evaluations
    rnd = random_vertex_sampling(small_mesh, 3, budget, QhullQuality(0.5, small_mesh.rho), seed=1)
    print(f"planner G*={result.quality_gstar:.4f} random({budget})={rnd.quality:.4f}")
    assert rnd.evaluations == budget
    assert result.quality_gstar > rnd.quality


def test_local_optimisation_monotone_and_inside_eregions(small_mesh, small_tree):
    ev = QhullQuality(0.5, small_mesh.rho)
    region = small_tree.leaf_of_vertex
    ptr, idx = vertex_neighbours(small_mesh.faces, small_mesh.n_vertices)
    # start from the worst force-closure grasp among some random leaf-innermost triples
    rng = np.random.default_rng(0)
    inner = small_tree.innermost_vertex[small_tree.leaves]
    starts = inner[np.stack([rng.choice(inner.size, 3, replace=False) for _ in range(300)])]
    fc, q = ev(small_mesh.vertices[starts], small_mesh.vertex_normals[starts])
    worst = int(np.argmin(np.where(fc, q, np.inf)))

    def evaluate(rows):
        return ev(small_mesh.vertices[rows], small_mesh.vertex_normals[rows])

    res = local_optimise(starts[worst], q[worst], region_of_vertex=region, neighbours=(ptr, idx),
                         evaluate=evaluate, seed=3)  # fmt: skip
    assert res.moves > 0
    assert np.all(np.diff(res.history) > 0)
    assert res.quality >= q[worst]
    # recompute independently: qualities along the path are what the evaluator says
    fc_path, q_path = evaluate(res.path)
    assert np.all(fc_path)
    np.testing.assert_allclose(q_path, res.history, rtol=1e-12)
    # every move changes one finger to a 1-ring neighbour in the same e-region
    for a, b in zip(res.path[:-1], res.path[1:], strict=True):
        changed = np.flatnonzero(a != b)
        assert changed.size == 1
        j = changed[0]
        assert b[j] in idx[ptr[a[j]] : ptr[a[j] + 1]]
        assert region[b[j]] == region[starts[worst][j]]
    # the end is a local optimum: no single in-region neighbour move improves
    end = res.path[-1]
    for j in range(3):
        nb = idx[ptr[end[j]] : ptr[end[j] + 1]]
        nb = nb[region[nb] == region[end[j]]]
        rows = np.repeat(end[None], nb.size, 0)
        rows[:, j] = nb
        f2, q2 = evaluate(rows)
        assert not np.any(f2 & (q2 > res.quality))


def test_plan_deterministic_by_seed(small_mesh, small_tree, small_plan):
    a, _ = small_plan
    b = plan(
        small_mesh,
        fingers=3,
        tree=small_tree,
        evaluator=QhullQuality(0.5, small_mesh.rho),
        seed=0,
        hand="none",
    )
    ja, jb = a.to_json(), b.to_json()
    ja.pop("timings"), jb.pop("timings")
    assert ja == jb


def test_plan_json_fields(small_mesh, small_plan):
    result, _ = small_plan
    out = json.loads(json.dumps(result.to_json()))
    for key in ("n_leaves", "tuples_total", "tuples_tested", "fraction_tested", "quality_g0", "quality_gstar",
                "rho", "contacts", "hand", "timings"):  # fmt: skip
        assert key in out
    assert out["hand"] is None
    assert len(out["contacts"]) == 3
    assert out["fraction_tested"] == pytest.approx(out["tuples_tested"] / out["tuples_total"])
    assert out["quality_gstar"] >= out["quality_g0"] > 0
    assert out["rho"] == pytest.approx(small_mesh.rho)
    for c in out["contacts"]:
        v = c["vertex"]
        np.testing.assert_allclose(c["point"], small_mesh.vertices[v])
        np.testing.assert_allclose(c["normal"], small_mesh.vertex_normals[v])
        assert c["leaf"] == result.tree.leaf_of_vertex[v]
    assert len({c["leaf"] for c in out["contacts"]}) == 3
    # G0 lies on the innermost vertices of distinct leaves
    g0 = np.array(out["g0_vertices"])
    assert set(g0.tolist()) <= set(result.tree.innermost_vertex[result.tree.leaves].tolist())
    for stage in ("load", "tree", "search", "kernels", "optimise"):  # stages of the run, inside its total
        assert 0 <= out["timings"][stage] <= out["timings"]["total"]
    # the options that decide the result are recorded (defaults included), so that a plan can be rerun
    params = out["params"]
    assert (params["leaf_budget"], params["max_evaluations"], params["hand_candidates"]) == (200, None, None)
    assert (params["cone"], params["seed"], params["hand"]) == ("exact", 0, "none")
    assert params["kernel"] == "custom"  # small_plan's own evaluator


@pytest.mark.parametrize("m", [4, 5])
def test_plan_more_fingers(small_mesh, m):
    tree, _, _ = auto_tree(small_mesh, m, leaf_budget=12)
    res = plan(
        small_mesh,
        fingers=m,
        tree=tree,
        evaluator=QhullQuality(0.5, small_mesh.rho),
        max_evaluations=150,
        hand="none",
    )
    assert res.tuples_tested <= 150
    assert res.params["truncated"] == (res.tuples_tested == 150)
    assert res.contact_vertex.shape == (m,)
    assert res.tuples_total == math.comb(tree.n_leaves, m)
    assert res.quality_gstar >= res.quality_g0 > 0


def test_plan_png(small_plan, tmp_path):
    from patchtree_jax.viz.contacts_plot import friction_cone_lines, plot_grasp

    result, _ = small_plan
    out = tmp_path / "grasp.png"
    plot_grasp(result.mesh, result.tree, result.contact_point, result.contact_normal, 0.5, out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # cone generators make the angle atan(mu) with the normal
    n = np.array([0.0, 0.0, 1.0])
    segs, rim = friction_cone_lines(np.zeros(3), n, 0.5, 1.0)
    d = segs[:, 1] - segs[:, 0]
    np.testing.assert_allclose(np.arccos(d @ n / np.linalg.norm(d, axis=1)), np.arctan(0.5), atol=1e-12)


def test_plan_bad_parameters(small_mesh):
    from patchtree_jax.errors import MeshError, ParameterError

    with pytest.raises(ParameterError):
        plan(small_mesh, fingers=2)
    with pytest.raises(ParameterError):
        plan(small_mesh, mu=-0.1)
    with pytest.raises(ParameterError):
        plan(small_mesh, hand="robotiq")
    with pytest.raises(ParameterError):
        plan(small_mesh, delta_tau=0.0)
    with pytest.raises(MeshError):
        plan("/nonexistent/thing.obj")
    for bad in (dict(rejection="bogus"), dict(batch_size=0), dict(leaf_budget=0), dict(hand_candidates=0),
                dict(max_evaluations=0), dict(seed=-1), dict(seed=0.5), dict(devices=0)):  # fmt: skip
        with pytest.raises(ParameterError, match=next(iter(bad))):
            plan(small_mesh, hand="none", **bad)
    import jax

    with pytest.raises(ParameterError, match=f"only {jax.device_count()} JAX devices"):
        plan(small_mesh, hand="none", devices=jax.device_count() + 1)
    with pytest.raises(ParameterError, match="XLA kernels' batches only"):
        plan(small_mesh, hand="none", devices=2, kernel="c")
    for not_a_mesh in (trimesh.creation.box(), (small_mesh.vertices, small_mesh.faces)):
        with pytest.raises(ParameterError, match="from_arrays"):
            plan(not_a_mesh, hand="none")
        with pytest.raises(ParameterError, match="ObjectMesh"):
            build_tree(not_a_mesh, delta_g=1.0, delta_tau=0.01)


def test_plan_refuses_a_tree_of_a_mesh_with_the_same_vertex_count(small_mesh, small_tree, tmp_path):
    """A tree of a mesh with the same vertex count but other positions (a stretched copy) or other faces
    is refused; the tree itself, saved and loaded again, is accepted."""
    from patchtree_jax.errors import ParameterError

    stretched = ObjectMesh.from_arrays(small_mesh.vertices * np.array([1.3, 1.0, 1.0]), small_mesh.faces)
    with pytest.raises(ParameterError, match="other vertex positions"):
        plan(stretched, fingers=3, tree=small_tree, hand="none")
    flipped = ObjectMesh.from_arrays(small_mesh.vertices, small_mesh.faces[::-1].copy())
    with pytest.raises(ParameterError, match="other faces"):
        plan(flipped, fingers=3, tree=small_tree, hand="none")
    small_tree.save(tmp_path / "t.npz")
    loaded = PatchTree.load(tmp_path / "t.npz")
    res = plan(small_mesh, fingers=3, tree=loaded, hand="none", evaluator=QhullQuality(0.5, small_mesh.rho))
    assert res.found


@pytest.mark.parametrize(
    "argv",
    [
        ["plan", "/nonexistent/mesh.obj", "--json"],
        ["plan", "no_such_asset", "--json"],
        ["plan", "pebble", "--mu", "-1", "--json"],
        ["plan", "pebble", "--delta-tau", "-0.01", "--json"],
        ["plan", "pebble", "--seed", "-1", "--json"],  # was an internal error after the whole search
    ],
)
def test_cli_bad_input_one_line_exit_2(argv, capsys):
    try:
        code = main(argv)
    except SystemExit as done:  # refused when the arguments are parsed
        code = done.code
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error" in err[0]


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--out", "{tmp}/missing/plan.json"], "output folder"),
        (["--png", "{tmp}/plan.jpeg"], "expected a .png"),
        (["--out", "{tmp}"], "is a folder"),
        (["--out", "{tmp}/plan.png"], "picture"),  # was written over the picture, exit 0
        (["--out", "{tmp}/../{tmpname}/plan.png"], "picture"),
    ],
)
def test_cli_plan_refuses_bad_outputs_before_planning(extra, message, tmp_path, capsys, monkeypatch):
    import patchtree_jax.search as search

    def no_planning(*args, **kwargs):
        raise AssertionError("planned before checking the outputs")

    monkeypatch.setattr(search, "plan", no_planning)
    png = tmp_path / "plan.png"
    extra = [a.format(tmp=tmp_path, tmpname=tmp_path.name) for a in extra]
    argv = ["plan", "pebble", "--hand", "none", "--png", str(png), *extra]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert list(tmp_path.iterdir()) == []  # nothing written, not even the picture


def test_cli_plan_refuses_to_write_over_its_mesh(tmp_path, capsys, monkeypatch):
    import shutil

    import patchtree_jax.search as search
    from patchtree_jax.mesh import asset_path

    monkeypatch.setattr(search, "plan", lambda *a, **k: pytest.fail("planned before checking the outputs"))
    mesh = tmp_path / Path(asset_path("pebble")).name
    shutil.copyfile(asset_path("pebble"), mesh)
    before = mesh.read_bytes()
    assert main(["plan", str(mesh), "--hand", "none", "--out", str(mesh)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is an input of this command" in err[0]
    assert mesh.read_bytes() == before


@pytest.mark.parametrize("argv", [["plan", "pebble", "--fingers", "2"], ["plan", "pebble", "--cone", "2"]])
def test_cli_argparse_rejects(argv):
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2


@pytest.mark.slow
def test_cli_plan_json_with_kernels(tmp_path, capsys):
    out = tmp_path / "plan.json"
    png = tmp_path / "plan.png"
    argv = ["plan", "cube", "--fingers", "3", "--hand", "none", "--leaf-budget", "30", "--json"]
    code = main([*argv, "--out", str(out), "--png", str(png)])
    assert code == 0
    printed = json.loads(capsys.readouterr().out)
    saved = json.loads(out.read_text())
    assert printed["quality_gstar"] == saved["quality_gstar"] >= saved["quality_g0"] > 0
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert len(saved["contacts"]) == 3


def test_plan_with_shadow_hand_keeps_feasibility(small_mesh, small_tree):
    """hand="shadow" (plan's default): G0 and G* are feasible; re-check G* independently with a fresh
    check_grasps call.  In the default run (about 35 s on a 2-core CPU), as the quick start plans so."""
    from patchtree_jax.hand import check_grasps

    ev = QhullQuality(0.5, small_mesh.rho)
    res = plan(small_mesh, fingers=3, tree=small_tree, evaluator=ev, hand="shadow", hand_candidates=64)
    assert res.hand is not None and res.hand.feasible
    assert res.quality_gstar >= res.quality_g0 > 0
    sol = check_grasps(small_mesh, res.contact_point[None], res.contact_normal[None], seed=0)[0]
    assert sol.feasible
    out = res.to_json()["hand"]
    assert out["feasible"] and len(out["fingers"]) == 3 and "qpos" in out and "object_pose" in out


@pytest.mark.slow
def test_kernel_planner_matches_brute_force_with_kernels(small_mesh, small_tree):
    from patchtree_jax.search import QualityEvaluator

    res = plan(small_mesh, fingers=3, tree=small_tree, hand="none")
    brute = brute_force_best(small_tree, small_mesh, 3, QualityEvaluator(mu=0.5, rho=small_mesh.rho))
    assert res.quality_gstar >= 0.99 * brute.quality


class BoundedQhull(QhullQuality):
    """The reference evaluator with the two-phase interface the planner's bound uses."""

    batch = 4096

    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        self.quality_rows = 0

    def force_closure_only(self, points, normals):
        return self(points, normals)[0]

    def quality_only(self, points, normals):
        self.quality_rows += points.shape[0]
        return self(points, normals)


def test_support_upper_bound_is_an_upper_bound(small_mesh):
    from patchtree_jax.search.evaluate import support_upper_bound

    rng = np.random.default_rng(4)
    rows = rng.integers(0, small_mesh.n_vertices, size=(100, 3))
    fc, q = QhullQuality(0.5, small_mesh.rho, edges=8)(
        small_mesh.vertices[rows], small_mesh.vertex_normals[rows]
    )
    ub = support_upper_bound(rows, small_mesh.vertices, small_mesh.vertex_normals, mu=0.5, rho=small_mesh.rho)
    assert fc.sum() > 5
    assert np.all(ub[fc] >= q[fc])


def test_pair_rotation_bound_is_zero_exactly_where_the_rotation_is_free():
    """Grasps swept through the angle at which turning about the line through two contacts becomes free
    (``test_grasp_quality.pair_rotation_grasps``): the pair-rotation bound is 0 past that angle, positive
    before it, and never below the quality of the inscribed 8-edge pyramids (Qhull)."""
    from test_grasp_quality import pair_rotation_grasps, reference_frames

    from patchtree_jax.search.evaluate import pair_rotation_bound, support_upper_bound

    mu, rho = 0.5, 0.03
    theta = np.arctan(mu) + np.linspace(-0.3, 0.3, 41)
    b = len(theta)
    points, normals = pair_rotation_grasps(np.random.default_rng(3), theta)
    fc, q = QhullQuality(mu, rho, edges=8)(points, normals)
    rows = np.arange(3 * b).reshape(b, 3)
    ub = support_upper_bound(rows, points.reshape(-1, 3), normals.reshape(-1, 3), mu=mu, rho=rho)
    past = theta > np.arctan(mu) + 1e-6
    assert np.all(ub[past] == 0) and not fc[past].any()
    assert np.all(ub >= q) and np.sum(fc) > 10
    # the bound alone: positive where o resists (before the angle), 0 past it
    s, t = reference_frames(normals)
    six = lambda v: np.concatenate([v, np.cross(points, v) / rho], -1)  # noqa: E731
    twist = pair_rotation_bound(points, six(normals), six(s), six(t), mu=mu, rho=rho)
    assert np.all(twist[past] == 0) and np.all(twist[theta < np.arctan(mu) - 1e-6] > 0)


def _same_or_tied(mesh, vertices_a, vertices_b) -> None:
    """The same contact vertices, or (the small ellipsoid is symmetric about its axes) another set whose
    Qhull quality ties with theirs to 1e-12: the two searches offer tied grasps in other orders."""
    if np.array_equal(np.sort(vertices_a), np.sort(vertices_b)):
        return
    ref = QhullQuality(0.5, mesh.rho)
    rows = np.stack([np.asarray(vertices_a), np.asarray(vertices_b)])
    fc, q = ref(mesh.vertices[rows], mesh.vertex_normals[rows])
    assert fc.all() and q[0] == pytest.approx(q[1], rel=1e-12), (vertices_a, vertices_b, q)


def test_bounded_evaluation_finds_the_same_g0(small_mesh, small_tree, small_plan):
    full, _ = small_plan
    ev = BoundedQhull(0.5, small_mesh.rho)
    res = plan(small_mesh, fingers=3, tree=small_tree, evaluator=ev, bound=True, hand="none")
    assert res.quality_g0 == pytest.approx(full.quality_g0, rel=1e-12)
    assert res.tuples_tested == full.tuples_tested
    # local moves skip the moves whose bound cannot gain, and still end at the same G*
    assert res.quality_gstar == pytest.approx(full.quality_gstar, rel=1e-12)
    _same_or_tied(small_mesh, res.contact_vertex, full.contact_vertex)
    assert res.tuples_force_closure is None  # not counted: the bound decides most tuples
    assert ev.quality_rows - res.optimisation["evaluations"] + res.params["quality_skipped_by_bound"] == (
        res.tuples_tested
    )
    ev = BoundedQhull(0.5, small_mesh.rho)
    counted = plan(
        small_mesh,
        fingers=3,
        tree=small_tree,
        evaluator=ev,
        bound=True,
        count_force_closure=True,
        hand="none",
    )
    assert counted.quality_g0 == pytest.approx(full.quality_g0, rel=1e-12)
    assert counted.tuples_force_closure == full.tuples_force_closure
    quality_rows = ev.quality_rows - counted.optimisation["evaluations"]
    assert quality_rows + counted.params["quality_skipped_by_bound"] == counted.tuples_force_closure


def test_bounded_brute_force_and_random_equal_exhaustive(small_mesh, small_tree):
    ev = BoundedQhull(0.5, small_mesh.rho)
    a = brute_force_best(small_tree, small_mesh, 3, ev, count_force_closure=True)
    b = brute_force_best(small_tree, small_mesh, 3, QhullQuality(0.5, small_mesh.rho))
    assert a.quality == pytest.approx(b.quality, rel=1e-12) and a.force_closure == b.force_closure
    assert ev.quality_rows < a.force_closure  # the bound skipped some
    c = brute_force_best(small_tree, small_mesh, 3, BoundedQhull(0.5, small_mesh.rho))
    assert c.quality == pytest.approx(b.quality, rel=1e-12) and c.force_closure is None
    _same_or_tied(small_mesh, c.vertices, b.vertices)
    rb = random_vertex_sampling(small_mesh, 3, 400, QhullQuality(0.5, small_mesh.rho), seed=2)
    for count in (True, False):
        ev = BoundedQhull(0.5, small_mesh.rho)
        ra = random_vertex_sampling(small_mesh, 3, 400, ev, seed=2, count_force_closure=count)
        assert ra.quality == pytest.approx(rb.quality, rel=1e-12)
        assert ra.force_closure == (rb.force_closure if count else None)


@requires_cxx
def test_plan_with_fused_c_kernel_matches_qhull_brute_force(small_mesh, small_tree):
    """``kernel="c"`` (the fused C++ quality kernel) in the planner, with 4-edge cones, against brute
    force over every leaf tuple with the float64 Qhull reference of the same cones."""
    res = plan(small_mesh, fingers=3, tree=small_tree, cone=4, kernel="c", hand="none")
    brute = brute_force_best(small_tree, small_mesh, 3, QhullQuality(0.5, small_mesh.rho, edges=4))
    assert res.quality_gstar >= 0.99 * brute.quality
    assert res.quality_g0 <= brute.quality * (1 + 1e-4) + 1e-6  # a certified lower bound never beats it
    with pytest.raises(Exception, match="kernel"):
        plan(small_mesh, fingers=3, tree=small_tree, kernel="opencl")


def test_auto_tree_takes_a_coarser_solid_where_the_icosahedron_exceeds_the_budget(caplog) -> None:
    """For 5 fingers on the cup, no icosahedron tree on the threshold ladders fits the 45-leaf budget
    (its coarsest has more leaves); the default then takes a coarser solid whose tree fits. A solid
    the caller names is kept: its coarsest tree, over the budget, with a warning naming C(t, 5)."""
    import logging

    from patchtree_jax.mesh import asset_path, load_mesh
    from patchtree_jax.search.planner import DELTA_G_LADDER, DELTA_TAU_LADDER_PER_RHO, LEAF_BUDGET
    from patchtree_jax.tree import build_tree

    mesh = load_mesh(asset_path("cup"))
    coarsest_ico = build_tree(
        mesh,
        delta_g=DELTA_G_LADDER[-1],
        delta_tau=DELTA_TAU_LADDER_PER_RHO[-1] * mesh.rho,
        solid="icosahedron",
    )
    assert coarsest_ico.n_leaves > LEAF_BUDGET[5]
    tree, _, _ = auto_tree(mesh, 5)
    assert tree.n_leaves <= LEAF_BUDGET[5]
    assert tree.params["solid"] in ("octahedron", "tetrahedron")
    with caplog.at_level(logging.WARNING, logger="patchtree_jax.search"):
        forced, _, _ = auto_tree(mesh, 5, solid="icosahedron")
    assert forced.params["solid"] == "icosahedron"
    assert forced.n_leaves == coarsest_ico.n_leaves
    assert f"C({coarsest_ico.n_leaves}, 5) = {math.comb(coarsest_ico.n_leaves, 5):.3g}" in caplog.text


@requires_cxx
def test_long_xla_kernel_runs_on_the_cpu_suggest_the_fused_kernel(caplog) -> None:
    """One warning after a minute of XLA quality kernels on the CPU (a thin pen with five fingers took
    338 s there against 7 s with kernel="c"); none for short runs or for the other kernels."""
    import jax

    from patchtree_jax.search.planner import SLOW_KERNEL_SECONDS, _hint_fused_kernel

    if jax.default_backend() != "cpu":
        pytest.skip("the hint is for the CPU")
    with caplog.at_level("WARNING", logger="patchtree_jax.search"):
        _hint_fused_kernel("jax", SLOW_KERNEL_SECONDS / 2)
        _hint_fused_kernel("c", 10 * SLOW_KERNEL_SECONDS)
        assert not caplog.records
        _hint_fused_kernel("jax", 2 * SLOW_KERNEL_SECONDS)
    assert len(caplog.records) == 1 and "--kernel c" in caplog.records[0].getMessage()


def test_auto_tree_bisection_picks_the_tree_of_the_finest_first_scan() -> None:
    """auto_tree bisects the delta_tau ladder (the leaf count falls along it: a larger delta_tau only
    prunes the torque stage). Reference: every ladder rung built in order, the first that fits the budget
    taken, solids and delta_g in the planner's order; and the leaf counts along each rung are monotone."""
    from patchtree_jax.mesh import asset_path, load_mesh
    from patchtree_jax.search.planner import (
        DELTA_G_LADDER,
        DELTA_TAU_LADDER_PER_RHO,
        LEAF_BUDGET,
        SOLID_LADDER,
        auto_tree,
    )
    from patchtree_jax.tree import build_tree

    mesh = load_mesh(asset_path("cup"))
    counts = {
        (sol, dg, c): build_tree(mesh, delta_g=dg, delta_tau=c * mesh.rho, solid=sol).n_leaves
        for sol in SOLID_LADDER
        for dg in DELTA_G_LADDER
        for c in DELTA_TAU_LADDER_PER_RHO
    }
    for sol in SOLID_LADDER:
        for dg in DELTA_G_LADDER:
            row = [counts[sol, dg, c] for c in DELTA_TAU_LADDER_PER_RHO]
            assert row == sorted(row, reverse=True), (sol, dg, row)
    for m in (3, 4, 5):
        first = next(key for key, n in counts.items() if n <= LEAF_BUDGET[m])  # dict order = scan order
        tree, dg, dt = auto_tree(mesh, m)
        assert (tree.params["solid"], dg) == first[:2] and dt == pytest.approx(first[2] * mesh.rho)
        assert tree.n_leaves == counts[first]


def test_plan_progress_shows_the_quick_test_at_work(small_mesh, small_tree, capsys):
    """The search's bar counted emitted leaf tuples only: `plan torus.stl -m 5` showed "0 tuples" for
    106 s while the quick test ran. The bar now also shows the elements the quick test has tested."""
    res = plan(small_mesh, fingers=3, tree=small_tree, evaluator=QhullQuality(0.5, small_mesh.rho),
               hand="none", progress=True)  # fmt: skip
    err = capsys.readouterr().err
    assert res.found
    assert "quick_tested=" in err


@requires_cxx
def test_plan_closes_the_bracket_the_kernel_leaves_open_on_a_well_balanced_grasp(tmp_path):
    """A thin disc's best three-finger grasp is well balanced (h(u) nearly flat around its minimum): the
    kernel's bracket stays wider than its tolerance even after the float64 redo. The plan closes it
    further in float64 (grasp.refine), and the bracket it reports holds the float64 Qhull qualities of
    the inscribed and circumscribed 32-edge pyramids. Where a bracket stays open, the report says the
    quality is a lower bound."""
    from patchtree_jax.grasp import grasp_quality
    from patchtree_jax.mesh import load_mesh
    from patchtree_jax.report import _summary_rows

    disc = trimesh.creation.cylinder(radius=0.04, height=0.004, sections=64)
    disc.export(tmp_path / "disc.ply")
    out = plan(load_mesh(tmp_path / "disc.ply"), fingers=3, hand="none", kernel="c").to_json()
    p = np.array([c["point"] for c in out["contacts"]])
    n = np.array([c["normal"] for c in out["contacts"]])
    mu, rho = out["mu"], out["rho"]
    kernel = grasp_quality(p[None], n[None], mu=mu, rho=rho, backend="c", return_info=True)
    assert not kernel.converged[0]  # the kernel alone leaves it open
    inscribed = QhullQuality(mu, rho, edges=32)(p[None], n[None])[1][0]
    circumscribed = QhullQuality(mu / math.cos(math.pi / 32), rho, edges=32)(p[None], n[None])[1][0]
    lower, upper = out["quality_gstar"], out["quality_gstar_upper"]
    assert 0 < inscribed <= circumscribed
    assert lower <= circumscribed * (1 + 1e-6) and upper >= inscribed * (1 - 1e-6)
    assert out["quality_gstar_converged"] is True and upper - lower <= 1e-4 * upper
    assert kernel.lower[0] <= lower <= upper <= kernel.upper[0] + 1e-7
    assert out["quality_g0_upper"] >= out["quality_g0"] and out["quality_g0_converged"] is True
    assert lower >= out["quality_g0"]
    rows = dict(_summary_rows({**out, "mesh": "disc.ply"}, {}))
    assert "lower bound" not in rows["d(G*)"]
    still_open = {**out, "mesh": "disc.ply", "quality_gstar_converged": False}
    rows = dict(_summary_rows(still_open, {}))
    assert "certified lower bound" in rows["d(G*)"] and f"{upper:.4f}" in rows["d(G*)"]


def test_a_refined_g0_that_beats_the_moves_grasp_is_kept(small_mesh, small_tree):
    """Where the refined brackets put G0 above the grasp the local moves ended on (their kernel lower
    bounds ranked it higher), G* is G0, with G0's bracket, and the plan says so. An evaluator whose
    refined G0 bracket lies a little higher stands in for an open kernel bracket."""

    class G0RefinedHigher(QualityEvaluator):
        def bracket(self, points, normals, *, refine_open=False):
            lower, upper, converged = super().bracket(points, normals, refine_open=refine_open)
            lower, upper = lower.copy(), upper.copy()
            lower[0] = upper[0] = max(lower) * 1.01
            return lower, upper, converged

    base = plan(small_mesh, fingers=3, tree=small_tree, hand="none")
    assert base.optimisation["moves"] > 0 and base.optimisation["g0_kept_after_refinement"] is False
    res = plan(small_mesh, fingers=3, tree=small_tree, hand="none",
               evaluator=G0RefinedHigher(mu=0.5, rho=small_mesh.rho))  # fmt: skip
    assert res.optimisation["g0_kept_after_refinement"] is True
    assert list(res.contact_vertex) == list(res.g0_vertex) == list(base.g0_vertex)
    raised = max(base.quality_gstar, base.quality_g0) * 1.01
    assert res.quality_gstar == res.quality_g0 == pytest.approx(raised)
    assert res.bracket_gstar == res.bracket_g0
