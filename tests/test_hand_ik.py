"""Batched JAX IK: forward-kinematics round trip, agreement with the MuJoCo reference solver."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from patchtree_jax.hand.ik_cpu import solve_ik_cpu
from patchtree_jax.hand.ik_jax import solve_batch, solver_arrays, start_postures
from patchtree_jax.hand.model import hand_info, load_shadow_hand

FINGERS = np.array([0, 1, 2])  # thumb, first and middle finger
N_REACHABLE = 6


def _targets() -> tuple[np.ndarray, np.ndarray]:
    """Pad points and opposed normals of random joint configurations (MuJoCo C forward kinematics),
    expressed in a random object frame; then two target sets too far apart for any hand."""
    model = load_shadow_hand()
    info = hand_info()
    arrs = solver_arrays()
    rng = np.random.default_rng(7)
    lo, hi = arrs.lower, arrs.upper
    data = mujoco.MjData(model)
    pts, nrm = [], []
    for _ in range(N_REACHABLE):
        data.qpos[:] = rng.uniform(lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo))
        mujoco.mj_kinematics(model, data)
        sites = info.pad_site[FINGERS]
        p = data.site_xpos[sites]
        n = data.site_xmat[sites].reshape(-1, 3, 3)[:, :, 2]
        rot = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
        t = rng.normal(size=3) * 0.1
        pts.append((p - t) @ rot)  # object frame: x_obj = R^T (x_world - t)
        nrm.append(-n @ rot)
    far = np.array([[0.0, 0.0, 0.15], [0.0, 0.0, -0.15], [0.02, 0.0, -0.15]])
    far_n = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [0.0, 0.0, -1.0]])
    pts += [far, 2.0 * far]
    nrm += [far_n, far_n]
    return np.asarray(pts), np.asarray(nrm)


@pytest.fixture(scope="module")
def problem():
    pts, nrm = _targets()
    starts = start_postures(4, seed=0)
    sol = solve_batch(pts, nrm, FINGERS[None], starts, chunk=len(pts))
    return pts, nrm, starts, sol


def test_round_trip_recovers_targets(problem):
    """Random configurations -> fingertip targets -> IK reaches them within 1 mm (best of 4 starts)."""
    _, _, _, sol = problem
    best = sol.cost[:N_REACHABLE, 0].argmin(axis=1)
    rows = np.arange(N_REACHABLE)
    dist = sol.dist[:N_REACHABLE, 0][rows, best]
    angle = np.degrees(sol.angle[:N_REACHABLE, 0][rows, best])
    assert dist.max() < 1e-3
    assert angle.max() < 5.0
    arrs = solver_arrays()
    q = sol.qpos[:N_REACHABLE, 0][rows, best]
    assert np.all(q >= arrs.lower - 1e-6) and np.all(q <= arrs.upper + 1e-6)


def test_far_targets_not_forced(problem):
    _, _, _, sol = problem
    assert sol.dist[N_REACHABLE:].min(axis=(1, 2)).max(axis=-1).min() > 0.02


def test_jax_agrees_with_mujoco_reference(problem):
    """Same targets and starts: MuJoCo least_squares + mj_jacSite and the JAX LM reach the same verdict
    (contact criteria: 2 mm, 20 degrees) and, where reachable, both reach the targets."""
    pts, nrm, starts, sol = problem
    for i in range(len(pts)):
        cpu = [solve_ik_cpu(pts[i], nrm[i], FINGERS, q0) for q0 in starts]
        cpu_ok = [r.dist.max() <= 2e-3 and np.degrees(r.angle.max()) <= 20.0 for r in cpu]
        jax_ok = (sol.dist[i, 0].max(-1) <= 2e-3) & (np.degrees(sol.angle[i, 0].max(-1)) <= 20.0)
        assert any(cpu_ok) == bool(jax_ok.any()), i
        if i < N_REACHABLE:
            assert min(r.dist.max() for r in cpu) < 1e-3
            assert sol.dist[i, 0].max(-1).min() < 1e-3
        else:
            assert min(r.dist.max() for r in cpu) > 0.02


@pytest.mark.slow  # three IK programs of their own: 90 s of a cold CI run (pytest -m slow)
def test_screened_solve_over_all_assignments_still_reaches_the_targets(problem):
    """With every sensible assignment (30 x 4 starts = 120 problems a candidate), only the 16 of least cost
    after 25 steps go on (the default screening): the reachable targets (MuJoCo C forward kinematics of
    random postures) are still reached within 1 mm and 5 degrees by some assignment, the far ones are
    not, and the screened problems' solutions are kept (finite, within the joint limits)."""
    from patchtree_jax.hand.assignment import finger_assignments
    from patchtree_jax.hand.ik_jax import IKOptions

    pts, nrm, starts, _ = problem
    table = finger_assignments(3)
    opts = IKOptions()
    assert 0 < opts.screen_iterations < opts.iterations and opts.screen_keep < table.shape[0] * len(starts)
    sol = solve_batch(pts, nrm, table, starts, chunk=len(pts), options=opts)
    dist = sol.dist.reshape(len(pts), -1, 3).max(-1)
    angle = np.degrees(sol.angle.reshape(len(pts), -1, 3)).max(-1)
    reached = (dist <= 1e-3) & (angle <= 5.0)
    assert reached[:N_REACHABLE].any(axis=1).all()
    assert dist[N_REACHABLE:].min() > 0.02
    arrs = solver_arrays()
    assert np.isfinite(sol.qpos).all() and np.isfinite(sol.cost).all()
    assert np.all(sol.qpos >= arrs.lower - 1e-6) and np.all(sol.qpos <= arrs.upper + 1e-6)
    # Each candidate's kept problems end where all 60 steps take them, the others where the screen's do.
    full = solve_batch(pts, nrm, table, starts, chunk=len(pts), options=IKOptions(screen_iterations=0))
    short = IKOptions(iterations=opts.screen_iterations, screen_iterations=0)
    early = solve_batch(pts, nrm, table, starts, chunk=len(pts), options=short)
    flat = lambda s: s.qpos.reshape(len(pts), -1, s.qpos.shape[-1])  # noqa: E731
    kept = np.argsort(early.cost.reshape(len(pts), -1), axis=1, kind="stable")[:, : opts.screen_keep]
    went_on = np.zeros(kept.shape[0:1] + (table.shape[0] * len(starts),), bool)
    np.put_along_axis(went_on, kept, True, axis=1)
    np.testing.assert_allclose(flat(sol)[went_on], flat(full)[went_on], atol=1e-5)
    np.testing.assert_allclose(flat(sol)[~went_on], flat(early)[~went_on], atol=1e-5)
    assert not np.allclose(flat(full)[went_on], flat(early)[went_on], atol=1e-5)
