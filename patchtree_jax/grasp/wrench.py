"""Contact frames and primitive wrench sets of point contacts with Coulomb friction (paper Section V-A).

Conventions (``shared/DESIGN.md``): the unit outward normal ``n`` of a contact gets the tangent frame
``s = normalize(n x a)``, ``t = n x s`` with ``a = e_x`` unless ``|n_x| >= 0.9``, then ``a = e_y``.  The
contact map ``G_i`` sends the force coordinates ``(f_n, f_s, f_t)`` (normal force first, tensile/outward
as in the paper) to the wrench ``(f; p x f / rho)``.  The primitive wrench set of unit normal force is the
disk ``W_i = {c_i + A_i (f_s, f_t)^T : f_s^2 + f_t^2 <= mu^2}`` with centre ``c_i = (n; p x n / rho)`` and
the 6x2 matrix ``A_i = [(s; p x s / rho), (t; p x t / rho)]``.  The linearised cone of ``k`` edges uses
the edge points ``c_i + mu (cos th_j A_i[:, 0] + sin th_j A_i[:, 1])``, ``th_j = 2 pi j / k``.

All functions are pure ``jax.numpy`` over trailing axes and work under ``jit``/``vmap``, but
``wrench_disks_f64``, the NumPy float64 twin of ``contact_wrench_disks`` for host-side float64 work.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np


def unit_normals(normals: jnp.ndarray) -> jnp.ndarray:
    """Normals ``[..., 3]`` scaled to unit length (a zero normal stays zero; callers flag it)."""
    norm = jnp.linalg.norm(normals, axis=-1, keepdims=True)
    return normals / jnp.where(norm > 0, norm, 1)


def tangent_frame(normals: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Tangent vectors ``s, t`` ``[..., 3]`` of unit normals ``[..., 3]`` by the DESIGN.md rule."""
    use_y = jnp.abs(normals[..., 0]) >= 0.9
    ex = jnp.array([1.0, 0.0, 0.0], dtype=normals.dtype)
    ey = jnp.array([0.0, 1.0, 0.0], dtype=normals.dtype)
    a = jnp.where(use_y[..., None], ey, ex)
    s = jnp.cross(normals, a)
    s = s / jnp.maximum(jnp.linalg.norm(s, axis=-1, keepdims=True), jnp.finfo(normals.dtype).tiny)
    t = jnp.cross(normals, s)
    return s, t


def contact_wrench_disks(
    points: jnp.ndarray, normals: jnp.ndarray, rho: jnp.ndarray | float
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Centres ``c [..., m, 6]`` and axes ``A [..., m, 6, 2]`` of the primitive wrench disks.

    ``points [..., m, 3]`` in metres (centre-of-mass frame), ``normals [..., m, 3]`` unit outward,
    ``rho`` the torque scale in metres (torque is divided by it, so wrenches are in newtons).
    """
    s, t = tangent_frame(normals)
    c = jnp.concatenate([normals, jnp.cross(points, normals) / rho], axis=-1)
    a_s = jnp.concatenate([s, jnp.cross(points, s) / rho], axis=-1)
    a_t = jnp.concatenate([t, jnp.cross(points, t) / rho], axis=-1)
    return c, jnp.stack([a_s, a_t], axis=-1)


def wrench_scale(centres: jnp.ndarray, axes: jnp.ndarray, mu: jnp.ndarray | float) -> jnp.ndarray:
    """``[...]``: a bound on the largest wrench norm over the disks, ``max_i |c_i| + mu sigma_i`` with
    ``sigma_i`` the largest singular value of disk i's axes, from ``centres [..., m, 6]`` and ``axes
    [..., m, 6, 2]``.  The kernels' tolerances are multiples of it times eps: where torques dwarf forces,
    the axes are far longer than the centres."""
    a_s, a_t = axes[..., 0], axes[..., 1]
    aa, bb, ab = (jnp.sum(x * y, axis=-1) for x, y in ((a_s, a_s), (a_t, a_t), (a_s, a_t)))
    sigma = jnp.sqrt(0.5 * (aa + bb) + jnp.sqrt((0.5 * (aa - bb)) ** 2 + ab**2))
    centre_norm = jnp.sqrt(jnp.sum(centres * centres, axis=-1))
    return jnp.max(centre_norm + jnp.asarray(mu)[..., None] * sigma, axis=-1)


def edge_angles(k: int, dtype=jnp.float32) -> jnp.ndarray:
    """The ``k`` edge angles ``2 pi j / k`` (radians) of the linearised friction cone."""
    return 2.0 * jnp.pi * jnp.arange(k, dtype=dtype) / k


def disk_boundary_points(
    centres: jnp.ndarray, axes: jnp.ndarray, mu: jnp.ndarray | float, k: int
) -> jnp.ndarray:
    """Wrenches ``[..., m * k, 6]`` at the ``k`` edge angles on each disk's boundary (contact-major)."""
    th = edge_angles(k, centres.dtype)
    # Elementwise, not einsum: a GPU runs float32 contractions in TF32 by default (~1e-3 relative), which
    # put these points off the disks and made the inner polytope stall (no facet visible) on GPUs.
    cos, sin = jnp.cos(th)[:, None], jnp.sin(th)[:, None]  # [k, 1]
    pts = centres[..., :, None, :] + mu * (
        axes[..., None, :, 0] * cos + axes[..., None, :, 1] * sin
    )  # [..., m, k, 6]
    return pts.reshape(*pts.shape[:-3], pts.shape[-3] * k, 6)


def grasp_matrix(points: jnp.ndarray, normals: jnp.ndarray, rho: jnp.ndarray | float) -> jnp.ndarray:
    """Grasp matrix ``G [..., 6, 3m]`` = (G_1, ..., G_m), columns (n, s, t) per contact (Section V-A)."""
    c, a = contact_wrench_disks(points, normals, rho)
    g = jnp.concatenate([c[..., None], a], axis=-1)  # [..., m, 6, 3]
    g = jnp.moveaxis(g, -3, -2)  # [..., 6, m, 3]
    return g.reshape(*g.shape[:-2], -1)


def wrench_disks_f64(points: np.ndarray, normals: np.ndarray, rho: float) -> tuple[np.ndarray, np.ndarray]:
    """Float64 NumPy twin of :func:`contact_wrench_disks`: centres ``c [..., m, 6]`` and axes
    ``A [..., m, 6, 2]`` of contacts ``points, normals [..., m, 3]`` (metres; normals unit outward,
    rescaled here) with torque scale ``rho`` (metres), by the DESIGN.md tangent-frame rule."""
    p = np.asarray(points, dtype=np.float64)
    n = np.asarray(normals, dtype=np.float64)
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    a = np.where((np.abs(n[..., :1]) >= 0.9), np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0]))
    s = np.cross(n, a)
    s /= np.linalg.norm(s, axis=-1, keepdims=True)
    t = np.cross(n, s)
    c = np.concatenate([n, np.cross(p, n) / rho], axis=-1)
    a_s = np.concatenate([s, np.cross(p, s) / rho], axis=-1)
    a_t = np.concatenate([t, np.cross(p, t) / rho], axis=-1)
    return c, np.stack([a_s, a_t], axis=-1)
