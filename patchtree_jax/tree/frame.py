"""The frame the Platonic solid is laid in on the Gauss sphere: the object's principal axes.

The paper subdivides each monotone patch by the facets of a Platonic solid on the Gauss sphere without
fixing the solid's orientation. In the file's frame the tree, and so the grasp found, depends on how the
object happens to be posed in its file: turning a potato by a random rotation moved G* by up to 18 %
(thirteenth session's check). Laid along the principal axes of the surface instead, the solid turns with
the object, and so does everything built on it: the tree of a rotated mesh is the rotated tree.

The axes are the eigenvectors of the area-weighted second moment ``sum_v a_v x_v x_v^T`` about the
centre of mass, in ascending order of eigenvalue; each axis points where the third moment
``sum_v a_v (x_v . e)^3`` is positive. Where that leaves the frame undetermined it falls back on the
file's axes, so that such an object keeps a deterministic frame (it is symmetric there, and its tree
no longer turns with it):

- a third moment within ``SKEW_TOLERANCE`` of zero (relative to ``sum a |x . e|^3``): the sign that
  turns the axis towards the file's axis it is closest to;
- two eigenvalues within ``EIGEN_TOLERANCE`` of each other (relative to the largest), e.g. a body of
  revolution: the distinct axis as above, and in the plane of the other two the file axis that lies
  most in it, projected;
- all three equal: the file's frame.

The frame is made right-handed by reversing the axis whose sign was least determined (with one axis
left to the file, that one: it is then the cross product of the other two). Within it the solid is
turned by one fixed generic rotation (``SOLID_TURN_ROTVEC``), so that no facet boundary lies in a
coordinate plane of the frame, where a symmetric object's normals would sit on it.
"""

from __future__ import annotations

import functools

import numpy as np

EIGEN_TOLERANCE = 1e-3
"""Second moments closer than this (relative to the largest) count as equal."""

SKEW_TOLERANCE = 1e-9
"""A third moment below this fraction of ``sum a |x . e|^3`` (rounding: the object is symmetric there)
leaves the axis's sign to the file."""

SOLID_TURN_ROTVEC = (0.3141, 0.2718, 0.1618)
"""A fixed generic turn (rotation vector, rad) of the solid within the principal frame: in its canonical
orientation the solid has edges in the coordinate planes, so the normals of a face perpendicular to an
axis, or of the vertices on a plane of symmetry, would lie on facet boundaries (ties)."""


def solid_rotation(vertices: np.ndarray, vertex_area: np.ndarray) -> np.ndarray:
    """``[3, 3]`` rotation taking the solid's canonical coordinates to the mesh frame: the principal
    frame turned by ``SOLID_TURN_ROTVEC``."""
    return principal_frame(vertices, vertex_area) @ _solid_turn()


@functools.cache
def _solid_turn() -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(SOLID_TURN_ROTVEC).as_matrix()


def principal_frame(vertices: np.ndarray, vertex_area: np.ndarray) -> np.ndarray:
    """``[3, 3]`` rotation whose columns are the surface's principal axes (module docstring), in the
    frame of ``vertices``.

    Args:
        vertices: ``[n, 3]`` m, centre-of-mass frame. vertex_area: ``[n]`` m², weights (e.g. the mixed
            Voronoi areas).
    """
    x = np.asarray(vertices, dtype=np.float64)
    a = np.asarray(vertex_area, dtype=np.float64)
    moment = np.einsum("v,vi,vj->ij", a, x, x)
    values, vectors = np.linalg.eigh(moment)  # ascending; columns
    scale = max(float(values[-1]), np.finfo(float).tiny)
    gaps = np.diff(values) / scale
    if gaps.max() <= EIGEN_TOLERANCE:
        return np.eye(3)
    axes = vectors.T.copy()  # rows
    if gaps.min() <= EIGEN_TOLERANCE:  # a degenerate pair: only the distinct axis is the object's
        distinct = 0 if gaps[0] > EIGEN_TOLERANCE else 2
        pair = [k for k in range(3) if k != distinct]
        e = axes[distinct]
        in_plane = np.eye(3) - np.outer(e, e)
        first = in_plane[np.argmax(np.linalg.norm(in_plane, axis=1))]
        axes[pair[0]] = first / np.linalg.norm(first)
        axes[pair[1]] = np.cross(e, axes[pair[0]])
    proj = x @ axes.T  # [n, 3]
    skew = np.einsum("v,vk->k", a, proj**3)
    spread = np.einsum("v,vk->k", a, np.abs(proj) ** 3)
    certainty = np.abs(skew) / np.maximum(spread, np.finfo(float).tiny)
    certainty = np.where(certainty > SKEW_TOLERANCE, certainty, 0.0)  # rounding: no sign at all
    file_sign = np.sign(axes[np.arange(3), np.argmax(np.abs(axes), axis=1)])
    sign = np.where(certainty > 0, np.sign(skew), file_sign)
    axes *= np.where(sign == 0, 1.0, sign)[:, None]
    if np.linalg.det(axes) < 0:  # among axes of no sign, the first (not the one rounding makes least)
        axes[np.argmin(certainty)] *= -1.0
    return axes.T
