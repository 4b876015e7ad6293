"""Sphere module: solid angles against closed forms and quadrature, solids, 4-split, location."""

from __future__ import annotations

import numpy as np
import pytest

from patchtree_jax.errors import ParameterError
from patchtree_jax.sphere import (
    N_FACETS,
    SOLIDS,
    containment_score,
    facet_triangles,
    locate_in_facets,
    locate_in_split,
    platonic_solid,
    solid_angle,
    split4,
    triangle_solid_angle,
)


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _lhuilier(a, b, c):
    """Spherical excess from the side arcs (L'Huilier's theorem), unsigned; an independent formula."""
    ea = np.arccos(np.clip(np.sum(b * c, -1), -1, 1))
    eb = np.arccos(np.clip(np.sum(c * a, -1), -1, 1))
    ec = np.arccos(np.clip(np.sum(a * b, -1), -1, 1))
    s = (ea + eb + ec) / 2
    prod = np.tan(s / 2) * np.tan((s - ea) / 2) * np.tan((s - eb) / 2) * np.tan((s - ec) / 2)
    return 4 * np.arctan(np.sqrt(np.clip(prod, 0, None)))


def _quadrature_solid_angle(a, b, c, order=240):
    """∫ over the flat triangle abc of (x·N)/|x|³ dA (Gauss–Legendre on the Duffy square)."""
    g, w = np.polynomial.legendre.leggauss(order)
    u = (g + 1) / 2
    wu = w / 2
    uu, vv = np.meshgrid(u, u, indexing="ij")
    ww = np.outer(wu, wu)
    s, t = uu, vv * (1 - uu)  # barycentric (s, t) over the triangle, Jacobian (1 - u)
    x = a + s[..., None] * (b - a) + t[..., None] * (c - a)
    n2 = np.cross(b - a, c - a)  # 2 * area * unit normal
    integrand = (x @ n2) / np.linalg.norm(x, axis=-1) ** 3
    return float(np.sum(integrand * ww * (1 - uu)))


def test_octant_is_half_pi_and_signed():
    ex, ey, ez = np.eye(3)
    assert solid_angle(ex, ey, ez) == pytest.approx(np.pi / 2, abs=1e-14)
    assert solid_angle(ex, ez, ey) == pytest.approx(-np.pi / 2, abs=1e-14)
    # scaling the vertices does not change the solid angle
    assert solid_angle(3 * ex, 0.2 * ey, 7 * ez) == pytest.approx(np.pi / 2, abs=1e-14)


def test_random_triangles_match_lhuilier_and_quadrature():
    rng = np.random.default_rng(3)
    a, b, c = (_unit(rng.normal(size=(200, 3))) for _ in range(3))
    omega = solid_angle(a, b, c)
    np.testing.assert_allclose(np.abs(omega), _lhuilier(a, b, c), rtol=1e-9, atol=1e-12)
    # sign = orientation
    det = np.einsum("ij,ij->i", a, np.cross(b, c))
    assert np.all(np.sign(omega) == np.sign(det))
    for i in range(5):
        ref = _quadrature_solid_angle(a[i], b[i], c[i])
        assert omega[i] == pytest.approx(ref, rel=1e-6, abs=1e-9)


def test_large_triangle_near_great_circle():
    # three points slightly north of the equator: the triangle holding the north pole has area ~2π
    ang = np.array([0.0, 2 * np.pi / 3, 4 * np.pi / 3])
    z = 0.05
    pts = _unit(np.stack([np.cos(ang), np.sin(ang), np.full(3, z)], axis=1))
    omega = solid_angle(pts[0], pts[1], pts[2])
    assert omega == pytest.approx(_lhuilier(pts[0], pts[1], pts[2]), rel=1e-10)
    assert np.pi < omega < 2 * np.pi


@pytest.mark.parametrize("name", SOLIDS)
def test_solid_facets_tessellate_sphere(name):
    vertices, faces = platonic_solid(name)
    assert faces.shape == (N_FACETS[name], 3)
    np.testing.assert_allclose(np.linalg.norm(vertices, axis=1), 1.0, atol=1e-15)
    tri = facet_triangles(name)
    omega = triangle_solid_angle(tri)
    np.testing.assert_allclose(omega, 4 * np.pi / N_FACETS[name], rtol=1e-12)  # congruent, CCW
    # Euler: V - E + F = 2
    edges = {tuple(sorted(e)) for f in faces for e in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0]))}
    assert len(vertices) - len(edges) + len(faces) == 2
    # every direction lies in the facet chosen by locate_in_facets (independent edge test)
    rng = np.random.default_rng(0)
    p = _unit(rng.normal(size=(5000, 3)))
    f = locate_in_facets(p, name)
    assert np.all(containment_score(p, tri[f]) >= -1e-12)
    # Monte Carlo area fractions
    frac = np.bincount(f, minlength=len(faces)) / len(p)
    np.testing.assert_allclose(frac, 1 / len(faces), atol=5 * np.sqrt(1 / len(faces) / len(p)))


def test_locate_in_facets_respects_allowed_mask():
    p = np.array([[0.0, 0.0, 1.0]])
    allowed = np.zeros((1, 8), bool)
    allowed[0, 3] = True
    assert locate_in_facets(p, "octahedron", allowed)[0] == 3


def test_unknown_solid():
    with pytest.raises(ParameterError):
        platonic_solid("cube")


def test_split4_partitions_parent():
    tri = facet_triangles("icosahedron")
    children = split4(tri)
    assert children.shape == (20, 4, 3, 3)
    omega_children = triangle_solid_angle(children)
    assert np.all(omega_children > 0)
    np.testing.assert_allclose(omega_children.sum(axis=1), triangle_solid_angle(tri), rtol=1e-12)
    # the three corner children are congruent; the central one is larger (projection distortion)
    np.testing.assert_allclose(omega_children[:, 0], omega_children[:, 1], rtol=1e-12)
    assert np.all(omega_children[:, 3] > omega_children[:, 0])
    # points of the parent lie in the located child and in no other child's interior
    rng = np.random.default_rng(1)
    p = _unit(rng.normal(size=(20000, 3)))
    f = locate_in_facets(p, "icosahedron")
    k = locate_in_split(p, tri[f])
    chosen = children[f, k]
    assert np.all(containment_score(p, chosen) >= -1e-12)
    others = containment_score(p[:, None, :], children[f])  # [n, 4]
    inside = others > 1e-12
    assert np.all(inside.sum(axis=1) <= 1)
    # Monte Carlo: child k of facet f receives a fraction Ω_k / 4π of uniform directions
    counts = np.bincount(f * 4 + k, minlength=80) / len(p)
    expected = omega_children.ravel() / (4 * np.pi)
    np.testing.assert_allclose(counts, expected, atol=5 * np.sqrt(1 / 80 / len(p)))


def test_deep_split_areas_sum():
    tri = facet_triangles("octahedron")[:1]
    level = tri
    for _ in range(6):
        level = split4(level).reshape(-1, 3, 3)
    assert level.shape[0] == 4**6
    assert triangle_solid_angle(level).sum() == pytest.approx(np.pi / 2, rel=1e-12)
