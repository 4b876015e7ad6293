"""Discrete curvature (Meyer et al. 2002) against closed forms, libigl and Gauss–Bonnet."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from patchtree_jax.mesh import ASSET_NAMES, asset_path, load_mesh, vertex_curvature
from patchtree_jax.mesh.mass import is_closed


def ellipsoid_closed_forms(v: np.ndarray, a: float, b: float, c: float) -> tuple[np.ndarray, np.ndarray]:
    """K and H (outward normal, H < 0) of x²/a² + y²/b² + z²/c² = 1 at points on it."""
    x, y, z = v.T
    h = np.sqrt(x**2 / a**4 + y**2 / b**4 + z**2 / c**4)
    gauss = 1.0 / ((a * b * c) ** 2 * h**4)
    mean = (x * x + y * y + z * z - a * a - b * b - c * c) / (2.0 * (a * b * c) ** 2 * h**3)
    return gauss, mean


def torus_closed_forms(v: np.ndarray, major: float, minor: float) -> tuple[np.ndarray, ...]:
    """K, H, kappa1 <= kappa2 of the torus about z (outward normal, H < 0 on the outer side)."""
    cos_v = (np.hypot(v[:, 0], v[:, 1]) - major) / minor
    gauss = cos_v / (minor * (major + minor * cos_v))
    mean = -(major + 2 * minor * cos_v) / (2 * minor * (major + minor * cos_v))
    k_tube = np.full(len(v), -1.0 / minor)
    k_ring = -cos_v / (major + minor * cos_v)
    return gauss, mean, np.minimum(k_tube, k_ring), np.maximum(k_tube, k_ring)


def relative_error(value: np.ndarray, exact: np.ndarray) -> np.ndarray:
    return np.abs(value - exact) / np.abs(exact)


# ---------------------------------------------------------------------------------------- spheres
@pytest.mark.parametrize("subdivisions", [3, 5])
def test_sphere_constant_curvature(subdivisions: int) -> None:
    radius = 0.04
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    c = vertex_curvature(sphere.vertices, sphere.faces)
    tol = 0.03 if subdivisions == 3 else 0.005
    assert (
        np.median(relative_error(c.gaussian_curvature, np.full(len(c.gaussian_curvature), radius**-2))) < tol
    )
    assert np.median(relative_error(c.mean_curvature, np.full(len(c.mean_curvature), -1 / radius))) < tol
    # paper's convention: both principal curvatures negative on a convex surface
    assert np.all(c.principal_curvatures < 0)
    assert np.all(c.principal_curvatures[:, 0] <= c.principal_curvatures[:, 1])
    # normals outward and radial
    radial = sphere.vertices / np.linalg.norm(sphere.vertices, axis=1, keepdims=True)
    assert np.min(np.einsum("ij,ij->i", radial, c.vertex_normals)) > 0.999
    assert c.vertex_area.sum() == pytest.approx(sphere.area, rel=1e-12)


@pytest.mark.parametrize("source", ["icosphere", "asset"])
def test_ellipsoid_median_error_below_half_percent(source: str) -> None:
    """Issue acceptance: semi-axes 5, 4, 3 cm, ~10k vertices, median rel. error of K and |H| < 0.5%."""
    a, b, c = 0.05, 0.04, 0.03
    if source == "icosphere":
        sphere = trimesh.creation.icosphere(subdivisions=5)
        vertices, faces = sphere.vertices * [a, b, c], sphere.faces
    else:
        raw = trimesh.load(asset_path("ellipsoid"), process=False)
        vertices, faces = np.asarray(raw.vertices), np.asarray(raw.faces)
        assert np.allclose((vertices**2 / np.array([a, b, c]) ** 2).sum(axis=1), 1.0, atol=1e-9)
    assert 9000 <= len(vertices) <= 11000
    curv = vertex_curvature(vertices, faces)
    gauss, mean = ellipsoid_closed_forms(vertices, a, b, c)
    err_k = relative_error(curv.gaussian_curvature, gauss)
    err_h = relative_error(np.abs(curv.mean_curvature), np.abs(mean))
    assert np.median(err_k) < 0.005, np.median(err_k)
    assert np.median(err_h) < 0.005, np.median(err_h)
    assert np.all(curv.mean_curvature < 0)
    assert np.percentile(err_k, 90) < 0.02 and np.percentile(err_h, 90) < 0.01
    # normals against the analytic gradient direction
    normal = vertices / np.array([a, b, c]) ** 2
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    assert np.min(np.einsum("ij,ij->i", normal, curv.vertex_normals)) > np.cos(np.radians(0.5))


def test_ellipsoid_through_load_mesh_matches_closed_form() -> None:
    """The bundled ellipsoid through the whole loader (COM frame, no repair, no refinement needed)."""
    mesh = load_mesh(asset_path("ellipsoid"))
    assert mesh.repairs == []
    gauss, mean = ellipsoid_closed_forms(mesh.vertices + mesh.com, 0.05, 0.04, 0.03)
    assert np.median(relative_error(mesh.gaussian_curvature, gauss)) < 0.005
    assert np.median(relative_error(mesh.mean_curvature, mean)) < 0.005
    assert mesh.mass == pytest.approx(1000 * 4 / 3 * np.pi * 0.05 * 0.04 * 0.03, rel=2e-3)
    # rho of a solid ellipsoid: I = m/5 (b²+c², a²+c², a²+b²), trace/3/m = 2(a²+b²+c²)/15
    assert mesh.rho == pytest.approx(np.sqrt(2 * (0.05**2 + 0.04**2 + 0.03**2) / 15), rel=2e-3)


# ---------------------------------------------------------------------------------------- cylinder
def test_cylinder_side_is_developable() -> None:
    radius, height = 0.03, 0.10
    raw = trimesh.load(asset_path("cylinder"), process=False)
    v, f = np.asarray(raw.vertices), np.asarray(raw.faces)
    curv = vertex_curvature(v, f)
    r = np.hypot(v[:, 0], v[:, 1])
    # side vertices at least two rings away from the sharp rims
    side = (np.abs(r - radius) < 1e-9) & (np.abs(v[:, 2]) < height / 2 - 0.006)
    assert side.sum() > 1000
    assert np.max(np.abs(curv.gaussian_curvature[side])) < 1e-6 / radius**2
    assert (
        np.median(relative_error(curv.mean_curvature[side], np.full(side.sum(), -1 / (2 * radius)))) < 0.005
    )
    k1, k2 = curv.principal_curvatures[side].T
    assert np.median(np.abs(k1 + 1 / radius)) < 0.01 / radius
    assert np.median(np.abs(k2)) < 0.01 / radius
    # flat caps away from rim: K = H = 0
    cap = (np.abs(np.abs(v[:, 2]) - height / 2) < 1e-12) & (r < radius - 0.006)
    assert (
        np.max(np.abs(curv.gaussian_curvature[cap])) < 1e-6
        and np.max(np.abs(curv.mean_curvature[cap])) < 1e-6
    )


# ---------------------------------------------------------------------------------------- torus
def test_torus_closed_forms_and_sign_change() -> None:
    major, minor = 0.04, 0.015
    raw = trimesh.load(asset_path("torus"), process=False)
    v, f = np.asarray(raw.vertices), np.asarray(raw.faces)
    curv = vertex_curvature(v, f)
    gauss, mean, k1, k2 = torus_closed_forms(v, major, minor)
    far_from_zero = np.abs(gauss) > 0.2 * np.abs(gauss).max()
    assert np.median(relative_error(curv.gaussian_curvature[far_from_zero], gauss[far_from_zero])) < 0.01
    assert np.median(relative_error(curv.mean_curvature, mean)) < 0.01
    scale = 1.0 / minor
    assert np.median(np.abs(curv.principal_curvatures[:, 0] - k1)) < 0.02 * scale
    assert np.median(np.abs(curv.principal_curvatures[:, 1] - k2)) < 0.02 * scale
    outer = np.hypot(v[:, 0], v[:, 1]) > major + 0.3 * minor
    inner = np.hypot(v[:, 0], v[:, 1]) < major - 0.3 * minor
    assert np.all(curv.gaussian_curvature[outer] > 0)
    assert np.all(curv.gaussian_curvature[inner] < 0)
    # total curvature of a torus is zero; the closed-form integral over the mesh area is too
    assert abs(curv.angle_defect.sum()) < 1e-9


# ---------------------------------------------------------------------------------------- Gauss–Bonnet
def closed_test_meshes() -> list[tuple[str, np.ndarray, np.ndarray]]:
    meshes = []
    for name in ASSET_NAMES:
        raw = trimesh.load(asset_path(name), process=False)
        meshes.append((name, np.asarray(raw.vertices), np.asarray(raw.faces)))
    for sub in (1, 3):
        s = trimesh.creation.icosphere(sub)
        meshes.append((f"icosphere{sub}", np.asarray(s.vertices), np.asarray(s.faces)))
    t = trimesh.creation.torus(0.05, 0.01)
    meshes.append(("trimesh_torus", np.asarray(t.vertices), np.asarray(t.faces)))
    return meshes


@pytest.mark.parametrize(
    "name,vertices,faces", closed_test_meshes(), ids=lambda x: x if isinstance(x, str) else ""
)
def test_gauss_bonnet_on_closed_meshes(name: str, vertices: np.ndarray, faces: np.ndarray) -> None:
    assert is_closed(faces, len(vertices)), name
    curv = vertex_curvature(vertices, faces)
    edges = trimesh.Trimesh(vertices, faces, process=False).edges_unique
    chi = len(vertices) - len(edges) + len(faces)
    assert curv.angle_defect.sum() == pytest.approx(2 * np.pi * chi, abs=1e-8)
    assert (curv.gaussian_curvature * curv.vertex_area).sum() == pytest.approx(2 * np.pi * chi, abs=1e-8)
    assert curv.vertex_area.sum() == pytest.approx(
        trimesh.Trimesh(vertices, faces, process=False).area, rel=1e-10
    )


def test_gauss_bonnet_on_loaded_real_meshes(shared_meshes) -> None:
    checked = 0
    for path in shared_meshes:
        mesh = load_mesh(path)
        if not mesh.is_watertight:
            continue
        defect = (mesh.gaussian_curvature * mesh.vertex_area).sum()
        assert defect == pytest.approx(2 * np.pi * mesh.euler, abs=1e-7), path.name
        checked += 1
    assert checked >= 3, f"only {checked} closed meshes among {len(shared_meshes)}"


# ---------------------------------------------------------------------------------------- libigl
def _interior(faces: np.ndarray, n: int) -> np.ndarray:
    from patchtree_jax.mesh.curvature import boundary_vertices

    return ~boundary_vertices(faces, n)


@pytest.mark.parametrize("refine", [None, "auto"])
def test_agrees_with_libigl_on_real_meshes(shared_meshes, refine) -> None:
    igl = pytest.importorskip("igl")
    for path in shared_meshes:
        mesh = load_mesh(path, refine=refine)
        v, f = mesh.vertices, mesh.faces
        interior = _interior(f, len(v))
        # angle defect: igl.gaussian_curvature
        defect = igl.gaussian_curvature(v, f)
        ours = mesh.gaussian_curvature * mesh.vertex_area
        assert np.allclose(ours[interior], defect[interior], atol=1e-10), path.name
        # mixed Voronoi area: igl.massmatrix(VORONOI). libigl takes a triangle's area from its edge
        # lengths, which loses digits on slivers (corners of 1e-4 deg on the refined milk carton: 1.4e-5
        # relative at 36 of 7,746 vertices); where it differs, the same rule in extended precision,
        # with areas from cross products, says which one rounding moved.
        area = igl.massmatrix(v, f, igl.MASSMATRIX_TYPE_VORONOI).diagonal()
        area_ext = _mixed_area_extended(v, f)
        area_tol = 1e-12 if np.finfo(np.longdouble).eps < 1e-18 else 1e-9
        assert np.allclose(mesh.vertex_area, area_ext, rtol=area_tol, atol=1e-18), path.name
        igl_area_rounded = ~np.isclose(area, area_ext, rtol=1e-9, atol=1e-18)
        assert igl_area_rounded.mean() < 0.01, path.name
        assert np.allclose(mesh.vertex_area[~igl_area_rounded], area[~igl_area_rounded], rtol=1e-9), path.name
        # mean curvature normal: M^-1 L V, H = (Delta x . n) / 2
        lap = igl.cotmatrix(v, f)
        hn = (lap @ v) / area[:, None]
        h_igl = 0.5 * np.einsum("ij,ij->i", hn, mesh.vertex_normals)
        # libigl's cotangents come from edge lengths, ours from dot/cross products: equal up to
        # rounding, which thin triangles (T-junction splits, refinement slivers) amplify. Where they
        # differ, the same formula in extended precision says which one rounding moved: on the mug,
        # libigl's by up to 4.4e-4 relative at 3 of 7,488 vertices, ours by 5e-10.
        h_ext = _mean_curvature_extended(v, f, area, mesh.vertex_normals)
        atol = 1e-7 * np.abs(h_igl).max()
        ext_tol = 1e-8 if np.finfo(np.longdouble).eps < 1e-18 else 1e-5  # longdouble may be double
        assert np.allclose(mesh.mean_curvature[interior], h_ext[interior], rtol=ext_tol, atol=atol), path.name
        igl_rounded = ~np.isclose(h_igl, h_ext, rtol=1e-6, atol=atol)
        assert igl_rounded.mean() < 0.01, path.name
        keep = interior & ~igl_rounded
        assert np.allclose(mesh.mean_curvature[keep], h_igl[keep], rtol=1e-5, atol=atol), path.name


def _mixed_area_extended(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Meyer's mixed Voronoi area in np.longdouble: in a triangle with no obtuse corner each vertex gets
    (|e_ij|^2 cot k + |e_ik|^2 cot j) / 8, in an obtuse one area / 2 at the obtuse corner and area / 4 at
    the others (area = |a x b| / 2, cot = a.b / |a x b|)."""
    x = v.astype(np.longdouble)
    p = x[f]
    double_area = np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    cot = np.empty((len(f), 3), np.longdouble)
    for k in range(3):
        a, b = p[:, (k + 1) % 3] - p[:, k], p[:, (k + 2) % 3] - p[:, k]
        cot[:, k] = np.einsum("ij,ij->i", a, b) / double_area
    obtuse = cot < 0
    out = np.zeros(len(v), np.longdouble)
    for k in range(3):
        j, l = (k + 1) % 3, (k + 2) % 3
        e_kj = np.sum((p[:, j] - p[:, k]) ** 2, axis=1)
        e_kl = np.sum((p[:, l] - p[:, k]) ** 2, axis=1)
        voronoi = (e_kj * cot[:, l] + e_kl * cot[:, j]) / 8
        mixed = np.where(obtuse[:, k], double_area / 4, double_area / 8)
        np.add.at(out, f[:, k], np.where(obtuse.any(axis=1), mixed, voronoi))
    return out.astype(np.float64)


def _mean_curvature_extended(
    v: np.ndarray, f: np.ndarray, area: np.ndarray, normals: np.ndarray
) -> np.ndarray:
    """H = (L v / area) . n / 2 with the cotangent Laplacian in np.longdouble (cot = a.b / |a x b| at each
    corner, as a check on both float64 computations), one loop over a triangle's 3 corners."""
    x = v.astype(np.longdouble)
    lap = np.zeros_like(x)
    for k in range(3):
        i, j, l = f[:, k], f[:, (k + 1) % 3], f[:, (k + 2) % 3]
        a, b = x[j] - x[i], x[l] - x[i]
        cross = np.cross(a, b)
        half_cot = 0.5 * (a * b).sum(1) / np.sqrt((cross * cross).sum(1))
        edge = half_cot[:, None] * (x[l] - x[j])  # the corner at i weighs the opposite edge j-l
        np.add.at(lap, j, edge)
        np.add.at(lap, l, -edge)
    hn = lap / np.asarray(area, np.longdouble)[:, None]
    return (0.5 * np.einsum("ij,ij->i", hn, np.asarray(normals, np.longdouble))).astype(np.float64)


def test_principal_directions_agree_with_libigl_quadric_fit_on_smooth_asset() -> None:
    """igl.principal_curvature (quadric fitting, another estimator) on the potato: close on average."""
    igl = pytest.importorskip("igl")
    raw = trimesh.load(asset_path("potato"), process=False)
    v, f = np.asarray(raw.vertices), np.asarray(raw.faces)
    curv = vertex_curvature(v, f)
    _, _, kmax, kmin = igl.principal_curvature(v, f)[:4]
    # libigl's sign: positive where convex; ours is the opposite, so -kappa1 is the largest
    ours = -curv.principal_curvatures
    scale = np.median(np.abs(kmax))
    assert np.median(np.abs(ours[:, 0] - kmax)) < 0.05 * scale
    assert np.median(np.abs(ours[:, 1] - kmin)) < 0.05 * scale


# ---------------------------------------------------------------------------------------- boundary
def test_open_surface_boundary_vertices_are_flagged_and_filled() -> None:
    """A hemisphere: boundary vertices flagged; their K, H filled from the interior (sphere values)."""
    radius = 0.05
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=radius)
    keep = sphere.triangles_center[:, 2] > 0
    hemi = trimesh.Trimesh(sphere.vertices, sphere.faces[keep], process=True)
    curv = vertex_curvature(hemi.vertices, hemi.faces)
    on_rim = np.zeros(len(hemi.vertices), bool)
    on_rim[np.unique(hemi.edges[trimesh.grouping.group_rows(hemi.edges_sorted, require_count=1)])] = True
    assert np.array_equal(curv.boundary_vertex, on_rim)
    assert np.all(np.abs(curv.gaussian_curvature[on_rim] * radius**2 - 1) < 0.1)
    assert np.all(np.abs(curv.mean_curvature[on_rim] * radius + 1) < 0.1)
    assert np.all(np.isfinite(curv.principal_curvatures))


# ---------------------------------------------------------------------------------------- invariance
@settings(max_examples=15, deadline=None)
@given(
    angles=st.tuples(*[st.floats(-np.pi, np.pi) for _ in range(3)]),
    shift=st.tuples(*[st.floats(-1.0, 1.0) for _ in range(3)]),
    scale=st.floats(0.01, 100.0),
)
def test_curvature_is_invariant_under_rigid_motion_and_scales_with_size(angles, shift, scale) -> None:
    """K -> K / s², H -> H / s, normals rotate with the mesh (a potato, not a symmetric shape)."""
    from scipy.spatial.transform import Rotation

    raw = trimesh.load(asset_path("potato"), process=False)
    v, f = np.asarray(raw.vertices), np.asarray(raw.faces)
    rot = Rotation.from_euler("xyz", angles).as_matrix()
    moved = scale * v @ rot.T + np.asarray(shift)
    a = vertex_curvature(v, f)
    b = vertex_curvature(moved, f)
    k_scale = np.abs(a.gaussian_curvature).max()
    h_scale = np.abs(a.mean_curvature).max()
    assert np.allclose(b.gaussian_curvature * scale**2, a.gaussian_curvature, atol=1e-8 * k_scale)
    assert np.allclose(b.mean_curvature * scale, a.mean_curvature, atol=1e-8 * h_scale)
    assert np.allclose(b.vertex_normals, a.vertex_normals @ rot.T, atol=1e-9)
    assert np.allclose(b.vertex_area, a.vertex_area * scale**2, rtol=1e-9)
