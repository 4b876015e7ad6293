"""Batched Levenberg–Marquardt inverse kinematics of the hand and the object pose, in JAX.

One *problem* is: contact points ``c_i`` and outward normals ``n_i`` ``[m, 3]`` in the object frame, an
assignment ``f [m]`` of fingers to contacts, and a start (joint angles ``q0``). Unknowns: the joint
angles ``q [nq]`` (wrist held at zero, the rest within their limits) and the object pose ``(R, t)``
(world = R object + t). Residuals (metres):

* ``r_p,i = p_{f_i}(q) - (R c_i + t)``                 fingertip pad point on its contact point,
* ``r_n,i = w_n (nu_{f_i}(q) + R n_i)``                 pad normal opposed to the surface normal,
* ``r_c,k = w_c relu(rho_k - sdf(R^T (x_k(q) - t)))`` keeps proxy spheres (centres ``x_k``, radii
  ``rho_k``) of the proximal/middle links out of the object (``sdf``: trilinear signed-distance grid);
* ``r_q   = w_q (q - q0)`` on the active joints         optional pull to the start (default w_q = 0:
  the LM damping alone keeps null-space motion small).

LM with a fixed number of iterations: step ``(J^T J + lam I) d = -J^T r`` (Levenberg; ``"marquardt"``
scales the damping by ``diag J^T J`` instead), joints on a bound whose step points outward frozen
(active set) and the others projected onto their limits, rotation updated on the manifold
``R <- Exp(d_w) R``. A step is kept only if the cost drops; the damping then follows the gain ratio
(Fletcher: ``/3`` above 0.75, ``*2`` below 0.25); a rejected step multiplies it by 4. All problems
of a batch run in lockstep under ``vmap``; candidates x assignments x starts form one batch. Most of
a candidate's problems (wrong finger assignments, poor starts) are hopeless after 25 of the 60 steps:
by default only its 16 best problems then go on (``IKOptions.screen_iterations``).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
from tqdm import tqdm

from patchtree_jax._programs import content_digest, stored_jit
from patchtree_jax.hand.kinematics import KinematicTree, kinematic_tree, pad_frames_and_jacobians
from patchtree_jax.hand.model import hand_info, load_shadow_hand

#: Default weights and schedule (shared with the CPU reference so that both solve the same problem).
NORMAL_WEIGHT_M = 0.01  # metres of residual per unit of normal mismatch (~10 mm per radian)
KABSCH_DEPTH_M = 0.02  # depth of the extra inward/outward points used to align normals at the start


@dataclass(frozen=True)
class IKOptions:
    """Solver settings (hashable: part of the jit cache key).

    ``screen_iterations`` / ``screen_keep``: after that many steps, only each candidate's
    ``screen_keep`` problems (of its assignments x starts) of least cost take the rest of the
    ``iterations``; the others stop where they are. On the planner's candidates of twelve objects (509
    grasps: six bundled ones, and the mug, can, bottle, milk carton, bunny and duck of ../shared/meshes)
    25 and 16 gave the same feasibility verdict for every grasp as the full run, at 1.8 to 2.1x its
    speed on a CPU; 20 lost three of the 76 feasible grasps (none an object's first), and 15 one mug
    grasp, its first feasible (BENCHMARKS.md, thirtieth to thirty-second sessions).
    ``screen_iterations=0`` runs every problem to the end."""

    iterations: int = 60
    normal_weight: float = NORMAL_WEIGHT_M
    reg_weight: float = 0.0
    lam0: float = 1e-4
    lam_min: float = 1e-9
    lam_max: float = 1e3
    damping: str = "levenberg"
    penetration_weight: float = 1.0
    screen_iterations: int = 25
    screen_keep: int = 16


def skew(v: jnp.ndarray) -> jnp.ndarray:
    """Cross-product matrices ``[..., 3, 3]`` of vectors ``[..., 3]``."""
    z = jnp.zeros_like(v[..., 0])
    return jnp.stack(
        [
            jnp.stack([z, -v[..., 2], v[..., 1]], -1),
            jnp.stack([v[..., 2], z, -v[..., 0]], -1),
            jnp.stack([-v[..., 1], v[..., 0], z], -1),
        ],
        -2,
    )


def so3_exp(w: jnp.ndarray) -> jnp.ndarray:
    """Rotation matrices ``[..., 3, 3]`` of rotation vectors ``[..., 3]`` (rad), Rodrigues' formula."""
    theta2 = jnp.sum(w * w, axis=-1)[..., None, None]
    theta = jnp.sqrt(jnp.maximum(theta2, 1e-30))
    small = theta2 < 1e-12
    a = jnp.where(small, 1.0 - theta2 / 6.0, jnp.sin(theta) / theta)
    b = jnp.where(small, 0.5 - theta2 / 24.0, (1.0 - jnp.cos(theta)) / jnp.maximum(theta2, 1e-30))
    k = skew(w)
    return jnp.eye(3, dtype=w.dtype) + a * k + b * (k @ k)


def kabsch(src: jnp.ndarray, dst: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Rigid ``(R [3,3], t [3])`` minimising ``sum |R src_k + t - dst_k|^2`` over points ``[k, 3]``."""
    cs, cd = src.mean(axis=0), dst.mean(axis=0)
    h = (src - cs).T @ (dst - cd)
    u, _, vt = jnp.linalg.svd(h)
    d = jnp.sign(jnp.linalg.det(vt.T @ u.T))
    d = jnp.where(d == 0, 1.0, d)
    r = vt.T @ jnp.diag(jnp.array([1.0, 1.0, 1.0], src.dtype).at[2].set(d)) @ u.T
    return r, cd - r @ cs


@dataclass(frozen=True, eq=False)
class SolverArrays:
    """Model constants the solver closes over (NumPy)."""

    tree: KinematicTree  # tracks the 5 pad sites, then the proxy sphere centres
    lower: np.ndarray  # [nq] rad (wrist: 0)
    upper: np.ndarray  # [nq] rad (wrist: 0)
    active: np.ndarray  # [nq] bool
    proxy_radius: np.ndarray  # [K] m, radii of the proxy spheres of the proximal/middle links


@functools.lru_cache(maxsize=1)
def solver_arrays() -> SolverArrays:
    """Constants of the Shadow Hand for the solvers (cached)."""
    info = hand_info()
    model = load_shadow_hand()
    bodies, centres, radii = link_proxies(model)
    tree = kinematic_tree(model, info.pad_site, bodies, centres)
    lower = np.where(info.active, info.joint_range[:, 0], 0.0)
    upper = np.where(info.active, info.joint_range[:, 1], 0.0)
    return SolverArrays(tree=tree, lower=lower, upper=upper, active=info.active, proxy_radius=radii)


def link_proxies(model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Spheres covering the capsule/sphere collision geoms of the proximal, middle and hub links.

    A capsule of radius r and half-length h becomes spheres of radius r at ``ceil(2h / (0.75 r)) + 1``
    evenly spaced points of its axis (the union misses at most 0.07 r of the capsule's depth).
    Returns bodies ``[K]``, centres ``[K, 3]`` (body frame, m) and radii ``[K]`` (m). The IK keeps
    these spheres out of the object (``sdf >= r``).
    """
    import mujoco

    bodies, centres, radii = [], [], []
    for g in range(model.ngeom):
        name = model.body(model.geom_bodyid[g]).name
        if model.geom_group[g] != 3 or not any(k in name for k in ("proximal", "middle", "thhub")):
            continue
        kind, size = model.geom_type[g], model.geom_size[g]
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, model.geom_quat[g])
        axis = mat.reshape(3, 3)[:, 2]
        if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
            n = int(np.ceil(2 * size[1] / (0.75 * size[0]))) + 1
            offsets = np.linspace(-size[1], size[1], n)
        elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            offsets = np.zeros(1)
        else:
            continue
        for z in offsets:
            bodies.append(model.geom_bodyid[g])
            centres.append(model.geom_pos[g] + z * axis)
            radii.append(size[0])
    return np.asarray(bodies), np.asarray(centres), np.asarray(radii)


def sdf_trilinear(values: jnp.ndarray, origin: jnp.ndarray, spacing, x: jnp.ndarray):
    """Signed distance and its gradient at points ``x [k, 3]`` from a grid ``values [G, G, G]``.

    Trilinear interpolation; points outside the grid take the value of the nearest boundary cell.
    Returns ``(sdf [k], grad [k, 3])``.
    """
    g = values.shape[0]
    u = (x - origin) / spacing
    i0 = jnp.clip(jnp.floor(u), 0, g - 2).astype(jnp.int32)
    f = jnp.clip(u - i0, 0.0, 1.0)
    ix, iy, iz = i0[:, 0], i0[:, 1], i0[:, 2]
    fx, fy, fz = f[:, 0], f[:, 1], f[:, 2]
    c = [[[values[ix + a, iy + b, iz + cc] for cc in (0, 1)] for b in (0, 1)] for a in (0, 1)]
    c00 = c[0][0][0] * (1 - fz) + c[0][0][1] * fz
    c01 = c[0][1][0] * (1 - fz) + c[0][1][1] * fz
    c10 = c[1][0][0] * (1 - fz) + c[1][0][1] * fz
    c11 = c[1][1][0] * (1 - fz) + c[1][1][1] * fz
    c0 = c00 * (1 - fy) + c01 * fy
    c1 = c10 * (1 - fy) + c11 * fy
    val = c0 * (1 - fx) + c1 * fx
    dx = c1 - c0
    dy = (c01 - c00) * (1 - fx) + (c11 - c10) * fx
    dz_ = [[c[a][b][1] - c[a][b][0] for b in (0, 1)] for a in (0, 1)]
    dz = (dz_[0][0] * (1 - fy) + dz_[0][1] * fy) * (1 - fx) + (dz_[1][0] * (1 - fy) + dz_[1][1] * fy) * fx
    return val, jnp.stack([dx, dy, dz], axis=-1) / spacing


def empty_sdf(dtype=np.float32) -> tuple[np.ndarray, np.ndarray, float]:
    """A grid far from everything (no penetration penalty)."""
    return np.full((2, 2, 2), 1.0, dtype=dtype), np.full(3, -1e3), 1.0


def _residual_and_jacobian(arrs: SolverArrays, opts: IKOptions, q, rot, t, q_ref, pts, nrm, fingers, sdf):
    """Residual ``[6m + nq + K]`` and Jacobian ``[6m + nq + K, nq + 6]`` (columns: q, t, w) of one problem."""
    dtype = q.dtype
    p_all, n_all, jp_all, jn_all = pad_frames_and_jacobians(arrs.tree, q)
    npad = 5
    p, nu, jp, jn = p_all[fingers], n_all[fingers], jp_all[fingers], jn_all[fingers]
    x, jx = p_all[npad:], jp_all[npad:]  # proxy centres [K, 3] and their Jacobians [K, 3, nq]
    m = pts.shape[0]
    nq = q.shape[0]
    rc = pts @ rot.T  # [m, 3]
    rn = nrm @ rot.T
    active = jnp.asarray(arrs.active, dtype)
    wn, wq = opts.normal_weight, opts.reg_weight
    r_p = p - (rc + t)
    r_n = wn * (nu + rn)
    r_q = wq * (q - q_ref) * active
    eye = jnp.broadcast_to(jnp.eye(3, dtype=dtype), (m, 3, 3))
    j_p = jnp.concatenate([jp * active, -eye, skew(rc)], axis=-1)  # [m, 3, nq+6]
    j_n = jnp.concatenate([wn * jn * active, jnp.zeros_like(eye), -wn * skew(rn)], axis=-1)
    j_q = jnp.concatenate([wq * jnp.diag(active), jnp.zeros((nq, 6), dtype)], axis=-1)
    # Penetration penalty: r_c = w_c relu(radius - sdf(R^T (x - t))) per proxy sphere.
    rel = x - t
    s_val, s_grad = sdf_trilinear(sdf[0], sdf[1], sdf[2], rel @ rot)
    g_world = s_grad @ rot.T
    viol = jnp.asarray(arrs.proxy_radius, dtype) - s_val
    on = (viol > 0).astype(dtype) * opts.penetration_weight
    r_c = on * viol
    j_c = jnp.concatenate(
        [
            -on[:, None] * jnp.einsum("ki,kij->kj", g_world, jx) * active,
            on[:, None] * g_world,
            -on[:, None] * jnp.cross(g_world, rel),
        ],
        axis=-1,
    )
    res = jnp.concatenate([r_p.reshape(-1), r_n.reshape(-1), r_q, r_c])
    jac = jnp.concatenate([j_p.reshape(3 * m, -1), j_n.reshape(3 * m, -1), j_q, j_c], axis=0)
    return res, jac


def _initial_pose(arrs: SolverArrays, q0, pts, nrm, fingers):
    """Object pose aligning contacts (and points KABSCH_DEPTH inside) to pads (and points outside)."""
    p_all, n_all, _, _ = pad_frames_and_jacobians(arrs.tree, q0)
    p, nu = p_all[fingers], n_all[fingers]
    src = jnp.concatenate([pts, pts - KABSCH_DEPTH_M * nrm], axis=0)
    dst = jnp.concatenate([p, p + KABSCH_DEPTH_M * nu], axis=0)
    return kabsch(src, dst)


def lm_start(arrs: SolverArrays, opts: IKOptions, pts, nrm, fingers, q0, sdf, rot0=None, t0=None):
    """The LM state of one problem before its first step: ``(q [nq], R [3, 3], t [3], residual [r],
    Jacobian [r, nq + 6], cost, damping)``; ``q0`` clipped to the limits, the pose by default the Kabsch
    alignment at ``q0`` (arguments as ``solve_one``)."""
    lower = jnp.asarray(arrs.lower, q0.dtype)
    upper = jnp.asarray(arrs.upper, q0.dtype)
    q0 = jnp.clip(q0, lower, upper)
    if rot0 is None:
        rot0, t0 = _initial_pose(arrs, q0, pts, nrm, fingers)
    res0, jac0 = _residual_and_jacobian(arrs, opts, q0, rot0, t0, q0, pts, nrm, fingers, sdf)
    return (q0, rot0, t0, res0, jac0, jnp.sum(res0 * res0), jnp.asarray(opts.lam0, q0.dtype))


def lm_steps(arrs: SolverArrays, opts: IKOptions, pts, nrm, fingers, q_ref, sdf, state, n_steps: int):
    """``n_steps`` LM steps of one problem from ``state`` (``lm_start``'s tuple); ``q_ref [nq]``: the
    clipped start the optional pull ``w_q (q - q_ref)`` refers to. Returns the state after them."""
    lower = jnp.asarray(arrs.lower, q_ref.dtype)
    upper = jnp.asarray(arrs.upper, q_ref.dtype)
    nq = q_ref.shape[0]

    def step(_, s):
        q, rot, t, res, jac, cost, lam = s
        g = jac.T @ res
        h = jac.T @ jac
        eye = jnp.eye(h.shape[0], dtype=h.dtype)
        if opts.damping == "marquardt":
            a = h + lam * (jnp.diag(jnp.diag(h)) + 1e-9 * eye)
        else:
            a = h + lam * eye
        d = -jnp.linalg.solve(a, g)
        # Active set: joints on a bound whose step points outward are frozen and the step re-solved.
        blocked = ((q <= lower) & (d[:nq] < 0)) | ((q >= upper) & (d[:nq] > 0))
        keep = jnp.concatenate([~blocked, jnp.ones(6, bool)])
        a = jnp.where(keep[:, None] & keep[None, :], a, 0.0) + jnp.diag(jnp.where(keep, 0.0, 1.0))
        d = -jnp.linalg.solve(a, jnp.where(keep, g, 0.0))
        q_new = jnp.clip(q + d[:nq], lower, upper)
        t_new = t + d[nq : nq + 3]
        rot_new = so3_exp(d[nq + 3 :]) @ rot
        res_new, jac_new = _residual_and_jacobian(
            arrs, opts, q_new, rot_new, t_new, q_ref, pts, nrm, fingers, sdf
        )
        cost_new = jnp.sum(res_new * res_new)
        ok = jnp.isfinite(cost_new) & (cost_new < cost)
        pick = lambda new, old: jnp.where(ok, new, old)  # noqa: E731
        predicted = -2.0 * (g @ d) - d @ (h @ d)
        ratio = (cost - cost_new) / jnp.maximum(predicted, 1e-30)
        factor = jnp.where(ok, jnp.where(ratio > 0.75, 1.0 / 3.0, jnp.where(ratio < 0.25, 2.0, 1.0)), 4.0)
        lam = jnp.clip(lam * factor, opts.lam_min, opts.lam_max)
        return (
            pick(q_new, q),
            pick(rot_new, rot),
            pick(t_new, t),
            pick(res_new, res),
            pick(jac_new, jac),
            pick(cost_new, cost),
            lam,
        )

    return jax.lax.fori_loop(0, n_steps, step, state)


def solve_one(arrs: SolverArrays, opts: IKOptions, pts, nrm, fingers, q0, sdf, rot0=None, t0=None):
    """Solve one problem with ``opts.iterations`` LM steps; returns (q [nq], R [3,3], t [3], cost).

    Args:
        pts, nrm: ``[m, 3]`` object-frame contacts (m) and unit outward normals.
        fingers: ``[m]`` int finger index per contact (FINGERS order).
        q0: ``[nq]`` start joint angles (rad); clipped to the limits.
        sdf: ``(values [G, G, G], origin [3], spacing)`` of the object (``empty_sdf()``: no penalty).
        rot0, t0: start object pose; by default the Kabsch alignment at ``q0``.
    """
    state = lm_start(arrs, opts, pts, nrm, fingers, q0, sdf, rot0, t0)
    q_ref = state[0]
    q, rot, t, _, _, cost, _ = lm_steps(arrs, opts, pts, nrm, fingers, q_ref, sdf, state, opts.iterations)
    return q, rot, t, cost


def contact_errors(arrs: SolverArrays, q, rot, t, pts, nrm, fingers):
    """Fingertip distance ``[m]`` (m) and pad-normal deviation ``[m]`` (rad) of a solution."""
    p_all, n_all, _, _ = pad_frames_and_jacobians(arrs.tree, q)
    p, nu = p_all[fingers], n_all[fingers]
    dist = jnp.linalg.norm(p - (pts @ rot.T + t), axis=-1)
    cosang = jnp.clip(-jnp.sum(nu * (nrm @ rot.T), axis=-1), -1.0, 1.0)
    return dist, jnp.arccos(cosang)


@functools.lru_cache(maxsize=8)
def _solve_batch_program(arrs: SolverArrays, opts: IKOptions):
    """``_solve_batch`` with the model and settings fixed, jitted (traced programs kept between runs)."""
    return stored_jit(
        functools.partial(_solve_batch, arrs, opts), name=f"ik.solve_batch/{content_digest(arrs, opts)}"
    )


def _solve_batch(arrs: SolverArrays, opts: IKOptions, pts, nrm, assignments, q_starts, sdf):
    """Candidates ``[C, m, 3]`` x assignments ``[A, m]`` x starts ``[S, nq]`` -> ``[C, A, S, ...]``.

    With screening (``0 < opts.screen_iterations < opts.iterations`` and ``opts.screen_keep < A S``)
    every problem takes ``screen_iterations`` steps, and only each candidate's ``screen_keep`` problems
    of least cost take the remaining steps; the others return their state after the screening steps."""
    n_a, n_s = assignments.shape[0], q_starts.shape[0]
    screen = 0 < opts.screen_iterations < opts.iterations and opts.screen_keep < n_a * n_s
    first = opts.screen_iterations if screen else opts.iterations

    def start_and_step(p, n, f, q0):
        state = lm_start(arrs, opts, p, n, f, q0, sdf)
        return lm_steps(arrs, opts, p, n, f, state[0], sdf, state, first)

    over_starts = jax.vmap(start_and_step, in_axes=(None, None, None, 0))
    over_assign = jax.vmap(over_starts, in_axes=(None, None, 0, None))
    states = jax.vmap(over_assign, in_axes=(0, 0, None, None))(pts, nrm, assignments, q_starts)
    n_c = pts.shape[0]
    if screen:
        flat = jax.tree.map(lambda x: x.reshape(n_c, n_a * n_s, *x.shape[3:]), states)
        cost = jnp.where(jnp.isfinite(flat[5]), flat[5], jnp.inf)
        _, keep = jax.lax.top_k(-cost, opts.screen_keep)  # [C, K]: least cost first
        rows = jnp.arange(n_c)[:, None]
        kept = jax.tree.map(lambda x: x[rows, keep], flat)
        lower, upper = (jnp.asarray(x, q_starts.dtype) for x in (arrs.lower, arrs.upper))
        q_ref = jnp.clip(q_starts, lower, upper)  # lm_start's clipped starts

        def go_on(p, n, f, qr, state):
            return lm_steps(arrs, opts, p, n, f, qr, sdf, state, opts.iterations - first)

        over_kept = jax.vmap(go_on, in_axes=(None, None, 0, 0, 0))
        done = jax.vmap(over_kept)(pts, nrm, assignments[keep // n_s], q_ref[keep % n_s], kept)
        flat = jax.tree.map(lambda full, part: full.at[rows, keep].set(part), flat, done)
        states = jax.tree.map(lambda x: x.reshape(n_c, n_a, n_s, *x.shape[2:]), flat)
    q, rot, t, cost = states[0], states[1], states[2], states[5]

    def errors(p, n, f, q_, rot_, t_):
        return contact_errors(arrs, q_, rot_, t_, p, n, f)

    e_starts = jax.vmap(errors, in_axes=(None, None, None, 0, 0, 0))
    e_assign = jax.vmap(e_starts, in_axes=(None, None, 0, 0, 0, 0))
    dist, ang = jax.vmap(e_assign, in_axes=(0, 0, None, 0, 0, 0))(pts, nrm, assignments, q, rot, t)
    return q, rot, t, cost, dist, ang


@dataclass(frozen=True, eq=False)
class BatchSolution:
    """Output of ``solve_batch`` (NumPy; C candidates, A assignments, S starts, m contacts).

    qpos ``[C, A, S, nq]`` rad; rot ``[C, A, S, 3, 3]`` and pos ``[C, A, S, 3]`` (m): object pose in
    world; cost ``[C, A, S]``; dist ``[C, A, S, m]`` m; angle ``[C, A, S, m]`` rad.
    """

    qpos: np.ndarray
    rot: np.ndarray
    pos: np.ndarray
    cost: np.ndarray
    dist: np.ndarray
    angle: np.ndarray


def start_postures(n_starts: int, seed: int = 0) -> np.ndarray:
    """Start joint angles ``[S, nq]``: the mid-range posture, then uniform draws in the middle 70% of
    each active joint's range (wrist zero). Fingers a solution does not use keep their start angles."""
    arrs = solver_arrays()
    info = hand_info()
    rng = np.random.default_rng(seed)
    lo, hi = arrs.lower, arrs.upper
    span = hi - lo
    draws = rng.uniform(lo + 0.15 * span, hi - 0.15 * span, size=(max(n_starts - 1, 0), len(lo)))
    return np.concatenate([info.q_nominal[None], draws], axis=0)[:n_starts]


def solve_batch(
    points: np.ndarray,
    normals: np.ndarray,
    assignments: np.ndarray,
    q_starts: np.ndarray,
    *,
    options: IKOptions | None = None,
    chunk: int = 64,
    dtype: np.dtype | type = np.float32,
    progress: bool = False,
    sdf: tuple[np.ndarray, np.ndarray, float] | None = None,
) -> BatchSolution:
    """Solve every candidate under every assignment from every start (batched JAX LM).

    Args:
        points, normals: ``[B, m, 3]`` object-frame contacts (m) and unit outward normals.
        assignments: ``[A, m]`` finger index per contact.
        q_starts: ``[S, nq]`` start joint angles (rad).
        chunk: candidates per compiled call at most; smaller batches are padded to a power of two
            (>= 4) and the last chunk to the chunk size, so that few shapes are ever compiled.
        dtype: float32 (default) or float64 (needs ``jax_enable_x64``).
        progress: tqdm bar on stderr over the chunks.
        sdf: the object's signed-distance grid (``ObjectDistance.sdf_grid()``) for the penetration
            penalty of the proxy spheres; None: no penalty.
    """
    arrs = solver_arrays()
    opts = options or IKOptions()
    points = np.asarray(points, dtype=np.float64)
    normals = np.asarray(normals, dtype=np.float64)
    b = points.shape[0]
    # Pad small batches up to a power of two (at least 4): few distinct shapes, few compilations.
    chunk = max(1, min(chunk, max(4, 1 << int(np.ceil(np.log2(max(b, 1)))))))
    outs = []
    # Host arrays in the kernel's dtypes (a conversion on the device would be a program of its own).
    a_j = np.asarray(assignments, np.int32)
    grid, origin, spacing = sdf if sdf is not None else empty_sdf()
    sdf_j = (np.asarray(grid, dtype), np.asarray(origin, dtype), np.asarray(spacing, dtype))
    s_j = np.asarray(q_starts, dtype)
    solve = _solve_batch_program(arrs, opts)
    for lo in tqdm(range(0, b, chunk), desc="hand IK", unit="chunk", disable=not progress):
        hi = min(lo + chunk, b)
        pad = chunk - (hi - lo)
        p = np.concatenate([points[lo:hi], np.repeat(points[hi - 1 : hi], pad, axis=0)], axis=0)
        n = np.concatenate([normals[lo:hi], np.repeat(normals[hi - 1 : hi], pad, axis=0)], axis=0)
        res = solve(np.asarray(p, dtype), np.asarray(n, dtype), a_j, s_j, sdf_j)
        outs.append([np.asarray(x, dtype=np.float64)[: hi - lo] for x in res])
    cat = [np.concatenate([o[k] for o in outs], axis=0) for k in range(6)]
    return BatchSolution(qpos=cat[0], rot=cat[1], pos=cat[2], cost=cat[3], dist=cat[4], angle=cat[5])
