"""Spherical triangles: solid angle (Van Oosterom–Strackee), the 4-split, point location.

A spherical triangle is given by its three unit vertices ``[..., 3, 3]`` (corner, xyz),
counter-clockwise seen from outside the sphere (``det(a, b, c) > 0``). Every function is
vectorised over the leading axes.
"""

from __future__ import annotations

import numpy as np

from patchtree_jax.sphere.solids import TIE_TOLERANCE, first_near_max


def solid_angle(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Signed solid angle ``[...]`` (steradian) subtended at the origin by the triangle (a, b, c).

    Van Oosterom & Strackee (1983), the formula the paper cites as [51]::

        tan(Ω/2) = a·(b×c) / (|a||b||c| + (a·b)|c| + (a·c)|b| + (b·c)|a|)

    evaluated with ``atan2`` so that the result is right for every size, in (-2π, 2π]. Positive
    when (a, b, c) is counter-clockwise seen from outside. For unit a, b, c it is the signed
    area of the spherical triangle with those vertices.

    Args:
        a, b, c: ``[..., 3]`` vertex vectors (any length > 0).
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    c = np.asarray(c, dtype=np.float64)
    la = np.linalg.norm(a, axis=-1)
    lb = np.linalg.norm(b, axis=-1)
    lc = np.linalg.norm(c, axis=-1)
    numerator = np.einsum("...i,...i->...", a, np.cross(b, c))
    denominator = (
        la * lb * lc
        + np.einsum("...i,...i->...", a, b) * lc
        + np.einsum("...i,...i->...", a, c) * lb
        + np.einsum("...i,...i->...", b, c) * la
    )
    return 2.0 * np.arctan2(numerator, denominator)


def triangle_solid_angle(triangles: np.ndarray) -> np.ndarray:
    """Signed solid angle ``[...]`` of triangles ``[..., 3, 3]`` (see :func:`solid_angle`)."""
    t = np.asarray(triangles, dtype=np.float64)
    return solid_angle(t[..., 0, :], t[..., 1, :], t[..., 2, :])


def _normalize(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def split4(triangles: np.ndarray) -> np.ndarray:
    """The paper's 4-split of spherical triangles ``[..., 3, 3]`` → ``[..., 4, 3, 3]``.

    The planar triangle (a, b, c) is split at its edge midpoints into four congruent
    triangles, which are projected onto S² (paper Fig. 1); the new vertices are the normalised
    edge midpoints ``m_ab, m_bc, m_ca``. Children, all counter-clockwise:
    0 = (a, m_ab, m_ca), 1 = (m_ab, b, m_bc), 2 = (m_ca, m_bc, c), 3 = (m_ab, m_bc, m_ca).
    """
    t = np.asarray(triangles, dtype=np.float64)
    a, b, c = t[..., 0, :], t[..., 1, :], t[..., 2, :]
    m_ab, m_bc, m_ca = _normalize(a + b), _normalize(b + c), _normalize(c + a)
    children = [
        np.stack([a, m_ab, m_ca], axis=-2),
        np.stack([m_ab, b, m_bc], axis=-2),
        np.stack([m_ca, m_bc, c], axis=-2),
        np.stack([m_ab, m_bc, m_ca], axis=-2),
    ]
    return np.stack(children, axis=-3)


def edge_plane_normals(triangles: np.ndarray) -> np.ndarray:
    """Unit normals ``[..., 3, 3]`` of the great-circle planes through each edge, pointing inside.

    Row j is the plane through corners j and j+1; a direction p lies in the (CCW) spherical
    triangle iff ``p · e_j ≥ 0`` for all three rows.
    """
    t = np.asarray(triangles, dtype=np.float64)
    return _normalize(np.cross(t, np.roll(t, -1, axis=-2)))


def containment_score(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """``min_j e_j · p̂`` ``[...]``: ≥ 0 inside, the sine of the angular distance to the nearest edge
    circle outside (negative). ``points [..., 3]``, ``triangles [..., 3, 3]`` (broadcast)."""
    p = _normalize(np.asarray(points, dtype=np.float64))
    e = edge_plane_normals(triangles)
    return np.min(np.einsum("...ji,...i->...j", e, p), axis=-1)


def split_planes(triangles: np.ndarray) -> np.ndarray:
    """Normals ``[..., 3, 3]`` of the three inner great circles of the 4-split of ``triangles [..., 3, 3]``.

    Row k (k = 0, 1, 2) is the plane through the two midpoints next to corner k, oriented so that
    ``p · row_k > 0`` on the side of corner child k (see :func:`split4`).
    """
    t = np.asarray(triangles, dtype=np.float64)
    a, b, c = t[..., 0, :], t[..., 1, :], t[..., 2, :]
    m_ab, m_bc, m_ca = _normalize(a + b), _normalize(b + c), _normalize(c + a)
    return np.stack([np.cross(m_ab, m_ca), np.cross(m_bc, m_ab), np.cross(m_ca, m_bc)], axis=-2)


def locate_in_split(
    points: np.ndarray, triangles: np.ndarray | None = None, *, planes: np.ndarray | None = None
) -> np.ndarray:
    """Child id ``[n]`` (0..3, :func:`split4`) of the 4-split of ``triangles [n, 3, 3]`` holding each point.

    Three side tests against the inner great circles (:func:`split_planes`): a point is in corner child
    k when it is strictly on corner k's side of circle k, in the central child otherwise. For a point
    inside its parent this is exact containment (points on an inner edge, within ``TIE_TOLERANCE``, go
    to the lower child id); a point numerically outside the parent goes to the child across the nearest
    inner circle.

    Args:
        points: ``[n, 3]`` directions.
        triangles: ``[n, 3, 3]`` parent triangle of each point, or
        planes: ``[n, 3, 3]`` precomputed :func:`split_planes` of the parents (cheaper when many points
            share a parent: compute once per parent and gather).
    """
    if planes is None:
        planes = split_planes(triangles)
    p = np.asarray(points, dtype=np.float64)
    s = np.einsum("nki,ni->nk", planes, p)
    score = np.concatenate([s, -np.max(s, axis=1, keepdims=True)], axis=1)
    return first_near_max(score, TIE_TOLERANCE * np.linalg.norm(p, axis=1))
