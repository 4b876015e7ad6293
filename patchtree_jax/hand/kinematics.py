"""Forward kinematics of the hand in JAX, from the model's body tree, with analytic pad Jacobians.

The tree is walked the way MuJoCo's ``mj_kinematics`` does it for hinge joints: a body's frame is its
parent's frame composed with the body offset ``(body_pos, body_quat)``, then rotated by ``qpos`` about
the joint axis through the joint anchor. Only hinge joints (at most one per body) are supported, which
is what the Shadow Hand has. Pad sites give the fingertip points and pad normals (site +z axis).

Jacobians are analytic, as in ``mj_jacSite``: for a hinge ``j`` that is an ancestor of the site,
``d p / d q_j = a_j x (p - x_j)`` and ``d n / d q_j = a_j x n`` (``a_j`` world axis, ``x_j`` world anchor).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
import mujoco
import numpy as np

from patchtree_jax.errors import HandError


@dataclass(frozen=True, eq=False)
class KinematicTree:
    """Static body tree of a hinge-only MuJoCo model (NumPy float64; ``nb`` bodies incl. world).

    Attributes:
        parent: ``[nb]`` parent body id (-1 for the world body 0); parents precede children.
        body_pos: ``[nb, 3]`` m, body_rot: ``[nb, 3, 3]`` offsets in the parent frame.
        joint_qadr: ``[nb]`` qpos index of the body's hinge, -1 if the body has none.
        joint_axis: ``[nb, 3]`` hinge axis (body frame), joint_pos: ``[nb, 3]`` anchor (body frame, m).
        site_body: ``[k]`` body of each tracked site; site_pos ``[k, 3]`` m, site_rot ``[k, 3, 3]``.
        ancestor_joint: ``[k, nq]`` bool, joint ``j`` moves site ``i``.
        joint_body: ``[nq]`` body of each joint.
        nq: number of joints.
    """

    parent: np.ndarray
    body_pos: np.ndarray
    body_rot: np.ndarray
    joint_qadr: np.ndarray
    joint_axis: np.ndarray
    joint_pos: np.ndarray
    site_body: np.ndarray
    site_pos: np.ndarray
    site_rot: np.ndarray
    ancestor_joint: np.ndarray
    joint_body: np.ndarray
    nq: int


def _rot(quat: np.ndarray) -> np.ndarray:
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat, dtype=np.float64))
    return mat.reshape(3, 3)


def kinematic_tree(
    model: mujoco.MjModel,
    site_ids: np.ndarray,
    extra_bodies: np.ndarray | None = None,
    extra_points: np.ndarray | None = None,
) -> KinematicTree:
    """Extract the body tree of ``model`` and the points to track: the sites ``site_ids [k]``, then
    optional extra points ``extra_points [e, 3]`` (m, identity frames) fixed in ``extra_bodies [e]``."""
    if model.nq != model.njnt or np.any(model.jnt_type != mujoco.mjtJoint.mjJNT_HINGE):
        raise HandError("forward kinematics here supports hinge-only models (nq == njnt)")
    nb = model.nbody
    joint_qadr = np.full(nb, -1, dtype=np.int64)
    joint_axis = np.zeros((nb, 3))
    joint_pos = np.zeros((nb, 3))
    for j in range(model.njnt):
        b = model.jnt_bodyid[j]
        if joint_qadr[b] >= 0:
            raise HandError(f"body {model.body(b).name} has more than one joint")
        joint_qadr[b] = model.jnt_qposadr[j]
        joint_axis[b] = model.jnt_axis[j] / np.linalg.norm(model.jnt_axis[j])
        joint_pos[b] = model.jnt_pos[j]
    parent = np.asarray(model.body_parentid, dtype=np.int64).copy()
    parent[0] = -1
    site_ids = np.asarray(site_ids, dtype=np.int64)
    site_body = np.asarray(model.site_bodyid[site_ids], dtype=np.int64)
    site_pos = np.asarray(model.site_pos[site_ids], dtype=np.float64).reshape(-1, 3)
    site_rot = np.stack([_rot(model.site_quat[s]) for s in site_ids]).reshape(-1, 3, 3)
    if extra_bodies is not None:
        extra_bodies = np.asarray(extra_bodies, dtype=np.int64)
        site_body = np.concatenate([site_body, extra_bodies])
        site_pos = np.concatenate([site_pos, np.asarray(extra_points, dtype=np.float64).reshape(-1, 3)])
        site_rot = np.concatenate([site_rot, np.broadcast_to(np.eye(3), (len(extra_bodies), 3, 3))])
    ancestor = np.zeros((len(site_body), model.nq), dtype=bool)
    for i, b in enumerate(site_body):
        while b > 0:
            if joint_qadr[b] >= 0:
                ancestor[i, joint_qadr[b]] = True
            b = parent[b]
    joint_body = np.asarray(model.jnt_bodyid, dtype=np.int64)[np.argsort(model.jnt_qposadr)]
    return KinematicTree(
        parent=parent,
        body_pos=np.asarray(model.body_pos, dtype=np.float64).copy(),
        body_rot=np.stack([_rot(q) for q in model.body_quat]),
        joint_qadr=joint_qadr,
        joint_axis=joint_axis,
        joint_pos=joint_pos,
        site_body=site_body,
        site_pos=site_pos,
        site_rot=site_rot,
        ancestor_joint=ancestor,
        joint_body=joint_body,
        nq=int(model.nq),
    )


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _matmul(a: jnp.ndarray, b: jnp.ndarray) -> jnp.ndarray:
    return jnp.einsum("...ij,...jk->...ik", a, b)


def _matvec(a: jnp.ndarray, v: jnp.ndarray) -> jnp.ndarray:
    return jnp.einsum("...ij,...j->...i", a, v)


def forward_kinematics(tree: KinematicTree, qpos: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """World body frames for joint angles ``qpos [..., nq]`` (rad).

    Returns ``xpos [..., nb, 3]`` (m) and ``xmat [..., nb, 3, 3]`` (columns: body axes in world),
    matching MuJoCo's ``data.xpos`` / ``data.xmat``.
    """
    qpos = jnp.asarray(qpos)
    batch = qpos.shape[:-1]
    dtype = qpos.dtype
    eye = jnp.eye(3, dtype=dtype)
    xpos = [jnp.zeros((*batch, 3), dtype)]
    xmat = [jnp.broadcast_to(eye, (*batch, 3, 3))]
    for b in range(1, len(tree.parent)):
        p = tree.parent[b]
        pos = xpos[p] + _matvec(xmat[p], jnp.asarray(tree.body_pos[b], dtype))
        mat = _matmul(xmat[p], jnp.asarray(tree.body_rot[b], dtype))
        qa = tree.joint_qadr[b]
        if qa >= 0:
            k = _skew(tree.joint_axis[b])
            angle = qpos[..., qa][..., None, None]
            k1, k2 = jnp.asarray(k, dtype), jnp.asarray(k @ k, dtype)
            local = eye + jnp.sin(angle) * k1 + (1.0 - jnp.cos(angle)) * k2
            jpos = jnp.asarray(tree.joint_pos[b], dtype)
            anchor = pos + _matvec(mat, jpos)
            mat = _matmul(mat, local)
            pos = anchor - _matvec(mat, jpos)
        xpos.append(pos)
        xmat.append(mat)
    return jnp.stack(xpos, axis=-2), jnp.stack(xmat, axis=-3)


def site_frames(tree: KinematicTree, qpos: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """World positions ``[..., k, 3]`` (m) and frames ``[..., k, 3, 3]`` of the tracked sites."""
    xpos, xmat = forward_kinematics(tree, qpos)
    dtype = xpos.dtype
    bmat = xmat[..., tree.site_body, :, :]
    pos = xpos[..., tree.site_body, :] + _matvec(bmat, jnp.asarray(tree.site_pos, dtype))
    mat = _matmul(bmat, jnp.asarray(tree.site_rot, dtype))
    return pos, mat


def pad_frames_and_jacobians(
    tree: KinematicTree, qpos: jnp.ndarray
) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """Pad points, pad normals and their joint Jacobians.

    Args:
        tree: from ``kinematic_tree`` with the pad sites tracked.
        qpos: ``[..., nq]`` rad.

    Returns:
        points ``[..., k, 3]`` m, normals ``[..., k, 3]`` unit (site +z axis),
        jac_points ``[..., k, 3, nq]`` m/rad, jac_normals ``[..., k, 3, nq]`` 1/rad.
    """
    xpos, xmat = forward_kinematics(tree, qpos)
    dtype = xpos.dtype
    bmat = xmat[..., tree.site_body, :, :]
    points = xpos[..., tree.site_body, :] + _matvec(bmat, jnp.asarray(tree.site_pos, dtype))
    normals = _matmul(bmat, jnp.asarray(tree.site_rot, dtype))[..., :, 2]
    jb = tree.joint_body
    jmat = xmat[..., jb, :, :]
    axes = _matvec(jmat, jnp.asarray(tree.joint_axis[jb], dtype))  # [..., nq, 3]
    anchors = xpos[..., jb, :] + _matvec(jmat, jnp.asarray(tree.joint_pos[jb], dtype))
    mask = jnp.asarray(tree.ancestor_joint, dtype)[..., None]  # [k, nq, 1]
    lever = points[..., :, None, :] - anchors[..., None, :, :]  # [..., k, nq, 3]
    jp = jnp.cross(axes[..., None, :, :], lever) * mask
    jn = jnp.cross(axes[..., None, :, :], normals[..., :, None, :]) * mask
    return points, normals, jnp.swapaxes(jp, -1, -2), jnp.swapaxes(jn, -1, -2)
