"""Reference IK on the CPU: MuJoCo C kinematics, ``mj_jacSite`` Jacobians, ``mujoco.minimize.least_squares``.

It solves the problem of ``ik_jax`` (same residuals and weights, see there) for one candidate, one
assignment and one start, independently of the JAX code: forward kinematics is ``mj_kinematics`` on
the hand model with pad sites, Jacobians are ``mj_jacSite`` (``d nu / d q = -[nu]x jacr``), and the
minimiser is MuJoCo's box-bounded Levenberg–Marquardt. The object rotation is ``R = Exp(r) R0``
with ``r`` a rotation vector about the start ``R0`` (its derivative uses the left Jacobian of SO(3)).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from mujoco import minimize

from patchtree_jax.hand.ik_jax import KABSCH_DEPTH_M, IKOptions
from patchtree_jax.hand.model import hand_info, load_shadow_hand


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _exp(r: np.ndarray) -> np.ndarray:
    theta = np.linalg.norm(r)
    k = _skew(r)
    if theta < 1e-8:
        return np.eye(3) + k + 0.5 * k @ k
    return np.eye(3) + np.sin(theta) / theta * k + (1 - np.cos(theta)) / theta**2 * k @ k


def _left_jacobian(r: np.ndarray) -> np.ndarray:
    """SO(3) left Jacobian: ``Exp(r + dr) = Exp(J_l(r) dr) Exp(r)`` to first order."""
    theta = np.linalg.norm(r)
    k = _skew(r)
    if theta < 1e-8:
        return np.eye(3) + 0.5 * k
    return np.eye(3) + (1 - np.cos(theta)) / theta**2 * k + (theta - np.sin(theta)) / theta**3 * k @ k


def _kabsch(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    cs, cd = src.mean(axis=0), dst.mean(axis=0)
    u, _, vt = np.linalg.svd((src - cs).T @ (dst - cd))
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    rot = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return rot, cd - rot @ cs


@dataclass(frozen=True, eq=False)
class CpuIKResult:
    """One reference solution: qpos ``[nq]`` rad, rot ``[3, 3]``, pos ``[3]`` m (object in world),
    dist ``[m]`` m (pad to contact), angle ``[m]`` rad (pad normal to opposed surface normal),
    cost (sum of squared residuals), iterations."""

    qpos: np.ndarray
    rot: np.ndarray
    pos: np.ndarray
    dist: np.ndarray
    angle: np.ndarray
    cost: float
    iterations: int


class _Problem:
    def __init__(self, pts, nrm, fingers, q0, rot0, opts: IKOptions):
        self.model = load_shadow_hand()
        self.data = mujoco.MjData(self.model)
        info = hand_info()
        self.active = np.flatnonzero(info.active)
        self.sites = info.pad_site[np.asarray(fingers)]
        self.pts, self.nrm = pts, nrm
        self.q_base = np.where(info.active, q0, 0.0)
        self.q_ref = self.q_base.copy()
        self.rot0 = rot0
        self.opts = opts
        self.jacp = np.zeros((3, self.model.nv))
        self.jacr = np.zeros((3, self.model.nv))

    def unpack(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        na = len(self.active)
        q = self.q_base.copy()
        q[self.active] = x[:na]
        return q, x[na : na + 3], x[na + 3 : na + 6], _exp(x[na + 3 : na + 6]) @ self.rot0

    def pads(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.data.qpos[:] = q
        mujoco.mj_kinematics(self.model, self.data)
        p = self.data.site_xpos[self.sites].copy()
        nu = self.data.site_xmat[self.sites].reshape(-1, 3, 3)[:, :, 2].copy()
        return p, nu

    def residual_one(self, x: np.ndarray) -> np.ndarray:
        q, t, _, rot = self.unpack(x)
        p, nu = self.pads(q)
        wn, wq = self.opts.normal_weight, self.opts.reg_weight
        r_p = p - (self.pts @ rot.T + t)
        r_n = wn * (nu + self.nrm @ rot.T)
        r_q = wq * (q - self.q_ref)[self.active]
        return np.concatenate([r_p.ravel(), r_n.ravel(), r_q])

    def residual(self, x: np.ndarray) -> np.ndarray:
        return np.stack([self.residual_one(x[:, k]) for k in range(x.shape[1])], axis=1)

    def jacobian(self, x: np.ndarray, _r: np.ndarray) -> np.ndarray:
        x = x[:, 0]
        q, _, rvec, rot = self.unpack(x)
        self.pads(q)
        mujoco.mj_comPos(self.model, self.data)  # cdof and subtree_com, which mj_jacSite reads
        m, na = len(self.sites), len(self.active)
        wn, wq = self.opts.normal_weight, self.opts.reg_weight
        jl = _left_jacobian(rvec)
        jac = np.zeros((6 * m + na, na + 6))
        for i, site in enumerate(self.sites):
            mujoco.mj_jacSite(self.model, self.data, self.jacp, self.jacr, site)
            nu = self.data.site_xmat[site].reshape(3, 3)[:, 2]
            rc, rn = rot @ self.pts[i], rot @ self.nrm[i]
            rows_p, rows_n = slice(3 * i, 3 * i + 3), slice(3 * m + 3 * i, 3 * m + 3 * i + 3)
            jac[rows_p, :na] = self.jacp[:, self.active]
            jac[rows_p, na : na + 3] = -np.eye(3)
            jac[rows_p, na + 3 :] = _skew(rc) @ jl
            jac[rows_n, :na] = -wn * _skew(nu) @ self.jacr[:, self.active]
            jac[rows_n, na + 3 :] = -wn * _skew(rn) @ jl
        jac[6 * m :, :na] = wq * np.eye(na)
        return jac


def solve_ik_cpu(
    points: np.ndarray,
    normals: np.ndarray,
    fingers: np.ndarray,
    q0: np.ndarray,
    *,
    options: IKOptions | None = None,
    max_iter: int = 200,
) -> CpuIKResult:
    """Reference solve of one IK problem with ``mujoco.minimize.least_squares``.

    Args:
        points, normals: ``[m, 3]`` object-frame contacts (m) and unit outward normals.
        fingers: ``[m]`` finger index per contact (``model.FINGERS`` order).
        q0: ``[nq]`` start joint angles (rad), clipped to the limits; the start object pose is the same
            Kabsch alignment as the JAX solver's.
        options: residual weights (``IKOptions``; its iteration count is not used here).
        max_iter: LM iterations at most.
    """
    opts = options or IKOptions()
    info = hand_info()
    pts = np.asarray(points, dtype=np.float64)
    nrm = np.asarray(normals, dtype=np.float64)
    nrm = nrm / np.linalg.norm(nrm, axis=-1, keepdims=True)
    lo = np.where(info.active, info.joint_range[:, 0], 0.0)
    hi = np.where(info.active, info.joint_range[:, 1], 0.0)
    q0 = np.clip(np.asarray(q0, dtype=np.float64), lo, hi)
    prob = _Problem(pts, nrm, fingers, q0, np.eye(3), opts)
    p0, nu0 = prob.pads(q0)
    rot0, t0 = _kabsch(
        np.concatenate([pts, pts - KABSCH_DEPTH_M * nrm]), np.concatenate([p0, p0 + KABSCH_DEPTH_M * nu0])
    )
    prob.rot0 = rot0
    act = prob.active
    x0 = np.concatenate([q0[act], t0, np.zeros(3)])
    big = 10.0
    bounds = [
        np.concatenate([lo[act], t0 - big, -np.full(3, big)]),
        np.concatenate([hi[act], t0 + big, np.full(3, big)]),
    ]
    x, trace = minimize.least_squares(
        x0, prob.residual, bounds=bounds, jacobian=prob.jacobian, max_iter=max_iter, verbose=0
    )
    q, t, _, rot = prob.unpack(x)
    p, nu = prob.pads(q)
    dist = np.linalg.norm(p - (pts @ rot.T + t), axis=-1)
    angle = np.arccos(np.clip(-np.sum(nu * (nrm @ rot.T), axis=-1), -1.0, 1.0))
    res = prob.residual_one(x)
    return CpuIKResult(
        qpos=q, rot=rot, pos=t, dist=dist, angle=angle, cost=float(res @ res), iterations=len(trace)
    )
