"""Primitive fingertip collision shapes (capsule or sphere) fitted to the shipped distal meshes.

Why: MJX collides two convex meshes with a separating-axis test whose cost grows with
faces × vertices and edges × edges of both hulls; it dominates the step of the held-object scene.
A capsule (or sphere) against the object's convex hull uses MJX's ``capsule_convex``
(``sphere_convex``): one pass over the hull's faces and edges, no edge × edge product.

Fit (per distal body, in the body frame, from the body's distal collision mesh
``f_distal_pst`` / ``th_distal_pst`` of ``right_hand.xml``):

1. ``H`` = the convex hull of the mesh vertices (what MuJoCo collides with); 4000 points are sampled
   uniformly on its surface (fixed seed, deterministic).
2. A capsule = segment ``p0 p1`` and radius ``r`` minimises ``sum_k (dist(x_k, p0 p1) - r)^2``
   over the samples (least squares on the distance to the capsule surface) subject to
   (a) the pad point ``p`` of ``hand.model.derive_pad`` (the point the IK puts on the object's
   surface) lying on the capsule surface, ``dist(p, p0 p1) = r``, and (b) the capsule staying within
   the hull's extent along the finger's long axis ``u`` (``u · p0 - r >= s_min``,
   ``u · p1 + r <= s_max``). The constraints enter as heavily weighted residuals.
   Without (a) the best capsule puts the pad 1.3–1.4 mm *inside* its surface (the fingertip is
   wider than deep); with (a) the capsule axis tilts ~8° toward the palm, following the tip's taper,
   and its normal at the pad is within a few degrees of the pad normal.
3. The sphere variant is the ball of radius ``r`` centred at the axis point nearest the pad: its
   surface also passes through the pad point.

``capsule_fit(body)`` returns the fit with its quality (RMS and extreme deviation of the hull
surface from the capsule, pad offset, normal angle) so callers and tests can check it.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.optimize import least_squares
from scipy.spatial import ConvexHull

from patchtree_jax.errors import SimulationError

#: Fingertip shapes ``build_scene`` accepts.
FINGERTIP_SHAPES: tuple[str, ...] = ("mesh", "capsule", "sphere")

_N_SAMPLES = 4000
_CONSTRAINT_WEIGHT = 10.0


@dataclass(frozen=True)
class FingertipFit:
    """A capsule fitted to a distal collision hull (body frame, metres).

    Attributes:
        body: distal body name.
        p0, p1: ``[3]`` ends of the capsule's axis segment.
        radius: capsule (and sphere) radius.
        sphere_centre: ``[3]`` axis point nearest the pad (centre of the sphere variant).
        pad_point, pad_normal: ``[3]`` the IK's pad site (origin, +z axis).
        pad_offset: signed distance of the pad point from the capsule surface (+ outside).
        pad_normal_angle_deg: angle between the capsule's outward normal at the pad and the pad normal.
        rms, max_outside, max_inside: RMS of the hull surface's distance from the capsule surface,
            the largest distance of hull surface outside it and inside it (≥ 0 each).
    """

    body: str
    p0: np.ndarray
    p1: np.ndarray
    radius: float
    sphere_centre: np.ndarray
    pad_point: np.ndarray
    pad_normal: np.ndarray
    pad_offset: float
    pad_normal_angle_deg: float
    rms: float
    max_outside: float
    max_inside: float

    @property
    def half_length(self) -> float:
        """Half-length of the axis segment (MuJoCo's second capsule size)."""
        return 0.5 * float(np.linalg.norm(self.p1 - self.p0))

    @property
    def centre(self) -> np.ndarray:
        return 0.5 * (self.p0 + self.p1)

    @property
    def quat(self) -> np.ndarray:
        """Quaternion (w x y z) turning +z onto the capsule axis ``p1 - p0``."""
        axis = (self.p1 - self.p0) / np.linalg.norm(self.p1 - self.p0)
        quat = np.zeros(4)
        mujoco.mju_quatZ2Vec(quat, axis)
        return quat


def _segment_distance(points: np.ndarray, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    d = p1 - p0
    t = np.clip(((points - p0) @ d) / max(float(d @ d), 1e-18), 0.0, 1.0)
    return np.linalg.norm(points - (p0 + t[:, None] * d), axis=-1)


def _sample_hull_surface(hull: ConvexHull, count: int, seed: int = 0) -> np.ndarray:
    tri = hull.points[hull.simplices]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    rng = np.random.default_rng(seed)
    face = rng.choice(len(tri), size=count, p=area / area.sum())
    a, b = rng.random((2, count))
    flip = a + b > 1.0
    a, b = np.where(flip, 1.0 - a, a), np.where(flip, 1.0 - b, b)
    t = tri[face]
    return t[:, 0] + a[:, None] * (t[:, 1] - t[:, 0]) + b[:, None] * (t[:, 2] - t[:, 0])


def fit_capsule(
    vertices: np.ndarray,
    along: np.ndarray,
    pad_point: np.ndarray,
    pad_normal: np.ndarray,
    body: str = "",
) -> FingertipFit:
    """Least-squares capsule through ``pad_point`` within the hull's extent along ``along``.

    Args:
        vertices: ``[k, 3]`` mesh vertices (body frame).
        along: ``[3]`` the finger's long direction (unit, pointing to the tip).
        pad_point, pad_normal: ``[3]`` pad site origin and outward unit normal.
    """
    hull = ConvexHull(np.asarray(vertices, dtype=np.float64))
    hull_vertices = hull.points[hull.vertices]
    samples = _sample_hull_surface(hull, _N_SAMPLES)
    u = np.asarray(along, dtype=np.float64) / np.linalg.norm(along)
    s = hull_vertices @ u
    s_min, s_max = float(s.min()), float(s.max())
    weight = _CONSTRAINT_WEIGHT * np.sqrt(len(samples))
    pad_point = np.asarray(pad_point, dtype=np.float64)

    def residuals(x: np.ndarray) -> np.ndarray:
        p0, p1, r = x[0:3], x[3:6], x[6]
        return np.concatenate(
            [
                _segment_distance(samples, p0, p1) - r,
                [
                    weight * (_segment_distance(pad_point[None], p0, p1)[0] - r),
                    weight * max(0.0, s_min + r - p0 @ u),
                    weight * max(0.0, p1 @ u + r - s_max),
                ],
            ]
        )

    centroid = hull_vertices.mean(axis=0)
    lateral = hull_vertices - np.outer(s, u)
    r0 = float(np.median(np.linalg.norm(lateral - (centroid - (centroid @ u) * u), axis=1)))
    mid, quarter = 0.5 * (s_min + s_max), 0.25 * (s_max - s_min)
    base = centroid - (centroid @ u) * u
    x0 = np.concatenate([base + (mid - quarter) * u, base + (mid + quarter) * u, [r0]])
    solution = least_squares(residuals, x0, x_scale=1e-3)
    p0, p1, radius = solution.x[0:3], solution.x[3:6], float(solution.x[6])
    if not (radius > 0 and np.isfinite(solution.x).all()):
        raise SimulationError(f"{body}: capsule fit failed")
    if (p1 - p0) @ u < 0:
        p0, p1 = p1, p0
    deviation = _segment_distance(samples, p0, p1) - radius
    d = p1 - p0
    t = float(np.clip(((pad_point - p0) @ d) / (d @ d), 0.0, 1.0))
    nearest = p0 + t * d
    outward = (pad_point - nearest) / np.linalg.norm(pad_point - nearest)
    normal = np.asarray(pad_normal, dtype=np.float64) / np.linalg.norm(pad_normal)
    return FingertipFit(
        body=body,
        p0=p0,
        p1=p1,
        radius=radius,
        sphere_centre=nearest,
        pad_point=pad_point,
        pad_normal=normal,
        pad_offset=float(np.linalg.norm(pad_point - nearest) - radius),
        pad_normal_angle_deg=float(np.degrees(np.arccos(np.clip(outward @ normal, -1.0, 1.0)))),
        rms=float(np.sqrt(np.mean(deviation**2))),
        max_outside=float(max(deviation.max(), 0.0)),
        max_inside=float(max(-deviation.min(), 0.0)),
    )


@functools.lru_cache(maxsize=8)
def capsule_fit(body_name: str) -> FingertipFit:
    """The capsule of a distal body of the shipped hand (cached), see the module docstring."""
    from patchtree_jax.hand.model import derive_pad, distal_frame, load_shadow_hand

    model = load_shadow_hand()
    # the long direction exactly as derive_pad takes it: hull centroid from the joint, normal to the axis
    _, _, vertices, _, _, along = distal_frame(model, body_name)
    pad_point, pad_normal = derive_pad(model, body_name)
    return fit_capsule(vertices, along, pad_point, pad_normal, body=body_name)
