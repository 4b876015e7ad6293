"""Kinematic feasibility of grasps on the Shadow Hand: ``check_grasps`` and ``HandSolution``.

A grasp (m object-frame contact points with outward normals) is *feasible* when, for some assignment of
the thumb and m-1 fingers to its contacts and some start, the batched IK (``ik_jax``) finds joint angles
and an object pose with

* every pad point within ``POSITION_TOL_M`` (2 mm) of its contact point,
* every pad normal within ``NORMAL_TOL_DEG`` (20°) of the opposed surface normal,
* every joint within its limits (wrist at zero), and
* no hand collision geometry more than ``PENETRATION_TOL_M`` (2 mm) inside the object.

Targets that cannot be reached (too far apart, wrong orientation) come out of the least-squares
solve with large residuals and are reported infeasible: nothing is forced.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import jax
import mujoco
import numpy as np
import trimesh

from patchtree_jax._programs import content_digest, stored_jit
from patchtree_jax.errors import HandError, ParameterError
from patchtree_jax.hand.assignment import finger_assignments
from patchtree_jax.hand.ik_jax import IKOptions, solve_batch, solver_arrays, start_postures
from patchtree_jax.hand.kinematics import forward_kinematics
from patchtree_jax.hand.model import DISTAL_BODIES, WRIST_JOINTS, hand_info, load_shadow_hand
from patchtree_jax.hand.penetration import hand_surface_samples, object_distance, penetration_depth

HAND_BATCH_CPU = 4
"""Candidates a caller hands ``check_grasps`` at a time, best first, until one is feasible, on a CPU:
the batched IK's time there grows with the batch (1.5 s for 4 random potato vertex triples, 12 s for
32, warm), and smaller calls are padded to 4 anyway, so no other program is compiled (BENCHMARKS.md,
twenty-seventh session)."""
HAND_BATCH_ACCELERATOR = 32  # on a GPU a batch runs in parallel


def default_hand_batch() -> int:
    """``HAND_BATCH_CPU`` on a CPU, ``HAND_BATCH_ACCELERATOR`` on an accelerator."""
    return HAND_BATCH_CPU if jax.default_backend() == "cpu" else HAND_BATCH_ACCELERATOR


POSITION_TOL_M = 0.002
NORMAL_TOL_DEG = 20.0
PENETRATION_TOL_M = 0.002


@functools.lru_cache(maxsize=1)
def pad_reach_bound_m() -> np.ndarray:
    """``[5, 5]`` m: an upper bound on the distance between two fingers' pad points over all joint angles
    (wrist at zero, so the palm is rigid).

    Each finger is a chain of hinges; the anchor of a hinge lies on its axis, so the distance between
    consecutive anchors, and from the last anchor to the pad, never changes. By the triangle inequality
    a pad stays within the sum ``L_f`` of those lengths of its finger's first anchor ``a_f``, which is
    fixed in the palm: ``|p_f - p_g| <= |a_f - a_g| + L_f + L_g``.
    """
    model = load_shadow_hand()
    info = hand_info()
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    first, length = [], []
    for site, body in zip(info.pad_site, info.distal_body, strict=True):
        chain, b = [], int(body)
        while b > 0:
            joints = [j for j in range(model.njnt) if model.jnt_bodyid[j] == b]
            if joints and model.joint(joints[0]).name not in WRIST_JOINTS:
                chain.append(np.asarray(data.xanchor[joints[0]], dtype=np.float64))
            b = int(model.body_parentid[b])
        points = [*chain[::-1], np.asarray(data.site_xpos[site], dtype=np.float64)]  # palm to pad
        first.append(points[0])
        length.append(sum(float(np.linalg.norm(q - p)) for p, q in zip(points[:-1], points[1:], strict=True)))
    first_arr, length_arr = np.array(first), np.array(length)
    gap = np.linalg.norm(first_arr[:, None] - first_arr[None], axis=-1)
    return gap + length_arr[:, None] + length_arr[None]


def within_reach(points: np.ndarray) -> np.ndarray:
    """``[B]`` bool: no two contacts of ``points [B, m, 3]`` (m) are farther apart than any two pads can
    be (``pad_reach_bound_m``) plus twice ``POSITION_TOL_M``. False proves a grasp infeasible without IK."""
    p = np.asarray(points, dtype=np.float64)
    spread = np.linalg.norm(p[:, :, None] - p[:, None], axis=-1).max(axis=(1, 2))
    return spread <= pad_reach_bound_m().max() + 2.0 * POSITION_TOL_M


@dataclass(frozen=True, eq=False)
class HandSolution:
    """The hand holding the object at one grasp (best attempt when infeasible).

    Attributes:
        feasible: all four criteria of the module docstring hold.
        fingers: distal body name per contact, in contact order (``("rh_thdistal", "rh_ffdistal", ..)``).
        qpos: joint angle by joint name (rad), every joint of ``right_hand.xml`` (wrist joints 0).
        qpos_array: ``[nq]`` the same in model (qpos) order.
        object_pos: ``[3]`` m, object_quat_wxyz: ``[4]``: the pose mapping object-frame (COM-frame) points
            into the world frame of ``right_hand.xml`` as shipped: ``x_world = R(quat) x_object + pos``.
        fingertip_error_mm: ``[m]`` distance of each pad point to its contact point.
        normal_error_deg: ``[m]`` angle between each pad normal and the opposed surface normal.
        penetration_mm: deepest hand collision-surface sample inside the object (0 if none).
        assignments_tried: number of finger assignments solved (each from every start).
        n_starts: IK starts per assignment.
    """

    feasible: bool
    fingers: tuple[str, ...]
    qpos: dict[str, float]
    qpos_array: np.ndarray
    object_pos: np.ndarray
    object_quat_wxyz: np.ndarray
    fingertip_error_mm: np.ndarray
    normal_error_deg: np.ndarray
    penetration_mm: float
    assignments_tried: int
    n_starts: int = 1
    finger_index: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int32))

    @property
    def object_rotation(self) -> np.ndarray:
        """``[3, 3]`` rotation matrix of ``object_quat_wxyz``."""
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, np.asarray(self.object_quat_wxyz, dtype=np.float64))
        return mat.reshape(3, 3)

    def to_json(self) -> dict:
        """JSON-ready dict: feasible, fingers, qpos, object_pose {pos, quat (w x y z)}, errors, counts."""
        return {
            "feasible": bool(self.feasible),
            "fingers": list(self.fingers),
            "qpos": {k: float(v) for k, v in self.qpos.items()},
            "object_pose": {
                "pos": [float(x) for x in self.object_pos],
                "quat": [float(x) for x in self.object_quat_wxyz],
            },
            "fingertip_error_mm": [float(x) for x in self.fingertip_error_mm],
            "normal_error_deg": [float(x) for x in self.normal_error_deg],
            "penetration_mm": float(self.penetration_mm),
            "assignments_tried": int(self.assignments_tried),
        }


def _quat_from_mat(mat: np.ndarray) -> np.ndarray:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(mat, dtype=np.float64).reshape(9))
    return quat


@functools.lru_cache(maxsize=1)
def _body_fk_program():
    tree = solver_arrays().tree
    return stored_jit(functools.partial(forward_kinematics, tree), name=f"hand.fk/{content_digest(tree)}")


def _body_fk(qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World body frames ``xpos [K, nb, 3]``, ``xmat [K, nb, 3, 3]`` (float64) of joint angles ``qpos
    [K, nq]``, computed in float32 on batches padded to a power of two (at least 16): few compilations."""
    k = qpos.shape[0]
    size = max(16, 1 << max(0, int(np.ceil(np.log2(max(k, 1))))))
    padded = np.concatenate([qpos, np.repeat(qpos[:1], size - k, axis=0)]) if 0 < k < size else qpos
    xpos, xmat = _body_fk_program()(np.asarray(padded, np.float32))
    return np.asarray(xpos, np.float64)[:k], np.asarray(xmat, np.float64)[:k]


def _as_trimesh(mesh) -> trimesh.Trimesh:
    if isinstance(mesh, trimesh.Trimesh):
        return mesh
    try:
        vertices, faces = np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64)
        return trimesh.Trimesh(vertices, faces, process=False)
    except AttributeError as exc:
        raise ParameterError("mesh must be an ObjectMesh or a trimesh.Trimesh") from exc


def solution_penetration(
    tm: trimesh.Trimesh, qpos: np.ndarray, rot: np.ndarray, pos: np.ndarray, radius: float
) -> np.ndarray:
    """Penetration depth (m) of the hand into the object for solutions ``qpos [K, nq]``, object poses
    ``rot [K, 3, 3]``, ``pos [K, 3]``; ``radius`` bounds the object about its origin. Returns ``[K]``."""
    model = load_shadow_hand()
    samples = hand_surface_samples(model)
    xpos, xmat = _body_fk(np.asarray(qpos))
    geoms = np.unique(samples.geom)
    gbody = model.geom_bodyid[geoms]
    gcentre = xpos[:, gbody] + np.einsum("kgij,gj->kgi", xmat[:, gbody], model.geom_pos[geoms])
    gcentre_obj = np.einsum("kji,kgj->kgi", rot, gcentre - pos[:, None, :])  # R^T (x - t)
    near = np.linalg.norm(gcentre_obj, axis=-1) <= radius + model.geom_rbound[geoms] + 1e-3  # [K, G]
    out = np.zeros(len(qpos))
    for k in np.flatnonzero(near.any(axis=1)):
        sel = np.isin(samples.geom, geoms[near[k]])
        body = samples.body[sel]
        world = xpos[k, body] + np.einsum("sij,sj->si", xmat[k, body], samples.local[sel])
        local = (world - pos[k]) @ rot[k]
        out[k] = penetration_depth(tm.vertices, tm.faces, local).max(initial=0.0)
    return out


def idle_finger_postures() -> np.ndarray:
    """Postures ``[V, nq]`` (rad) tried for the fingers that touch nothing: extended (all zero),
    curled (J3, J2, J1 at their upper limits) and bent back (J3 at its lower limit); the thumb and
    the wrist entries are unused placeholders (zero)."""
    info = hand_info()
    names = info.joint_names
    extended = np.zeros(info.nq)
    curled = np.zeros(info.nq)
    back = np.zeros(info.nq)
    for j, name in enumerate(names):
        if info.finger_of_joint[j] <= 0:
            continue
        if name[-2:] in ("J3", "J2", "J1"):
            curled[j] = info.joint_range[j, 1]
        if name.endswith("J3"):
            back[j] = info.joint_range[j, 0]
    return np.stack([extended, curled, back])


def check_grasps(
    mesh,
    points: np.ndarray,
    normals: np.ndarray,
    *,
    seed: int = 0,
    n_starts: int = 4,
    progress: bool = False,
    assignments: str = "sensible",
    options: IKOptions | None = None,
    chunk: int | None = None,
    max_penetration_checks: int = 4,
    penalize_penetration: bool = True,
) -> list[HandSolution]:
    """Check grasps for Shadow Hand feasibility with batched IK (JAX), one ``HandSolution`` per grasp.

    Args:
        mesh: the object (``ObjectMesh`` or ``trimesh.Trimesh``) in the frame of ``points``.
        points: ``[B, m, 3]`` contact points, object (COM) frame, metres; 2 <= m <= 5.
        normals: ``[B, m, 3]`` outward unit surface normals at the contacts.
        seed: seed of the random IK starts (the first start is always the mid-range posture).
        n_starts: IK starts per assignment.
        progress: tqdm bar on stderr over the batches.
        assignments: finger subsets tried (see ``finger_assignments``).
        options: LM settings.
        chunk: candidates per compiled IK call (default 64 on CPU, 512 on accelerators).
        max_penetration_checks: contact-feasible IK solutions (best first) tested for penetration per grasp.
        penalize_penetration: keep the proximal/middle links out of the object during the IK (signed
            distance grid penalty); the exact check afterwards is always done.

    Returns:
        ``B`` solutions; for each grasp the first feasible one found, else the best attempt.
    """
    pts = np.asarray(points, dtype=np.float64)
    nrm = np.asarray(normals, dtype=np.float64)
    if pts.ndim != 3 or pts.shape[-1] != 3 or nrm.shape != pts.shape:
        raise ParameterError(f"points and normals must both be [B, m, 3], got {pts.shape} and {nrm.shape}")
    if not (np.isfinite(pts).all() and np.isfinite(nrm).all()):
        raise ParameterError("points and normals must be finite")
    if n_starts < 1:
        raise ParameterError(f"n_starts must be >= 1, got {n_starts}")
    lengths = np.linalg.norm(nrm, axis=-1, keepdims=True)
    if np.any(lengths < 1e-12):
        raise ParameterError("normals must be non-zero")
    nrm = nrm / lengths
    b, m = pts.shape[:2]
    if b == 0:
        return []
    table = finger_assignments(m, assignments)
    starts = start_postures(n_starts, seed)
    if chunk is None:
        chunk = 64 if jax.default_backend() == "cpu" else 512
    tm = _as_trimesh(mesh)
    sdf = object_distance(tm.vertices, tm.faces).sdf_grid() if penalize_penetration else None
    sol = solve_batch(pts, nrm, table, starts, options=options, chunk=chunk, progress=progress, sdf=sdf)
    n_a, n_s = table.shape[0], starts.shape[0]
    kk = n_a * n_s
    dist = sol.dist.reshape(b, kk, m)
    ang = np.degrees(sol.angle.reshape(b, kk, m))
    cost = sol.cost.reshape(b, kk)
    qpos = sol.qpos.reshape(b, kk, -1)
    rot = sol.rot.reshape(b, kk, 3, 3)
    pos = sol.pos.reshape(b, kk, 3)
    arrs = solver_arrays()
    in_limits = np.all((qpos >= arrs.lower - 1e-6) & (qpos <= arrs.upper + 1e-6), axis=-1)
    contact_ok = (dist.max(-1) <= POSITION_TOL_M) & (ang.max(-1) <= NORMAL_TOL_DEG) & in_limits
    order = np.lexsort((np.where(np.isfinite(cost), cost, np.inf), ~contact_ok), axis=-1)  # [b, kk]

    radius = float(np.linalg.norm(tm.vertices, axis=1).max())
    rows = np.arange(b)
    chosen = order[:, 0].copy()
    pen = np.full(b, np.inf)
    resolved = np.zeros(b, dtype=bool)
    idle = idle_finger_postures()  # [V, nq]
    info = hand_info()
    for r in range(min(max_penetration_checks, kk)):
        k = order[:, r]
        todo = np.flatnonzero(~resolved & contact_ok[rows, k])
        if todo.size == 0:
            break
        # Fingers without a contact keep their start angles from the IK; try the idle postures too.
        used = np.zeros((todo.size, len(DISTAL_BODIES)), dtype=bool)
        np.put_along_axis(used, table[k[todo] // n_s], True, axis=1)
        unused_joint = (info.finger_of_joint >= 0) & ~np.take_along_axis(
            used, np.maximum(info.finger_of_joint, 0)[None].repeat(todo.size, 0), axis=1
        )  # [t, nq]
        base = qpos[todo, k[todo]]  # [t, nq]
        idle_b = np.broadcast_to(idle[None], (todo.size, *idle.shape))
        variants = np.concatenate([base[:, None], idle_b], axis=1)
        variants = np.where(unused_joint[:, None, :], variants, base[:, None, :])  # [t, V+1, nq]
        n_v = variants.shape[1]
        depth_v = solution_penetration(
            tm,
            variants.reshape(-1, variants.shape[-1]),
            np.repeat(rot[todo, k[todo]], n_v, axis=0),
            np.repeat(pos[todo, k[todo]], n_v, axis=0),
            radius,
        ).reshape(todo.size, n_v)
        pick = depth_v.argmin(axis=1)
        depth = depth_v[np.arange(todo.size), pick]
        qpos[todo, k[todo]] = variants[np.arange(todo.size), pick]
        better = depth < pen[todo]
        chosen[todo[better]] = k[todo[better]]
        pen[todo[better]] = depth[better]
        resolved[todo[depth <= PENETRATION_TOL_M]] = True
    unchecked = np.flatnonzero(~np.isfinite(pen))
    if unchecked.size:
        k = chosen[unchecked]
        u = unchecked
        pen[u] = solution_penetration(tm, qpos[u, k], rot[u, k], pos[u, k], radius)

    out = []
    for i in range(b):
        k = int(chosen[i])
        fingers = table[k // n_s]
        q = qpos[i, k]
        feasible = bool(contact_ok[i, k] and pen[i] <= PENETRATION_TOL_M)
        out.append(
            HandSolution(
                feasible=feasible,
                fingers=tuple(DISTAL_BODIES[f] for f in fingers),
                qpos={name: float(q[j]) for j, name in enumerate(info.joint_names)},
                qpos_array=q.copy(),
                object_pos=pos[i, k].copy(),
                object_quat_wxyz=_quat_from_mat(rot[i, k]),
                fingertip_error_mm=dist[i, k] * 1e3,
                normal_error_deg=ang[i, k],
                penetration_mm=float(pen[i] * 1e3),
                assignments_tried=int(n_a),
                n_starts=int(n_s),
                finger_index=np.asarray(fingers, dtype=np.int32),
            )
        )
    if any(not np.isfinite(s.qpos_array).all() for s in out):
        raise HandError("IK produced non-finite joint angles")
    return out
