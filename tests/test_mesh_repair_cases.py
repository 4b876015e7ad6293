"""Reviewer cases of mesh loading, against analytic references: a coarse cone refined (apex kept), a
hollow ball (cavity wound inward), two cubes sharing an edge (non-manifold but closed), and the message
on a low-poly mesh."""

from __future__ import annotations

import logging

import numpy as np
import pytest
import trimesh

from patchtree_jax.mesh import load_mesh, mass_properties
from patchtree_jax.mesh.mass import boundary_cancels, is_closed
from patchtree_jax.mesh.refine import CORNER_DEFECT_RAD, angle_defects, corner_vertices, loop_subdivide

DENSITY = 1000.0


def _save(mesh: trimesh.Trimesh, path) -> str:
    mesh.export(str(path))
    return str(path)


# --- 1. cone points survive refinement


def test_corner_defect_bound_is_the_cap_of_the_crease_deviation() -> None:
    assert CORNER_DEFECT_RAD == pytest.approx(2 * np.pi * (1 - np.cos(np.radians(25.0))))
    assert CORNER_DEFECT_RAD == pytest.approx(0.5887, abs=1e-4)


def test_cone_apex_is_a_corner_and_stays_put() -> None:
    r, h = 0.03, 0.08
    cone = trimesh.creation.cone(radius=r, height=h)
    v, f = np.asarray(cone.vertices), np.asarray(cone.faces)
    apex = int(np.argmax(v[:, 2]))
    # analytic angle defect of a cone of half-angle alpha: 2 pi (1 - sin alpha); a 32-gon has it up to
    # the facets' shortfall (the developed side is 32 chords, not the arc)
    alpha = np.arctan2(r, h)
    sector = 32 * 2 * np.arcsin(np.sin(np.pi / 32) * np.sin(alpha))  # 32 apex angles of the side faces
    assert angle_defects(v, f)[apex] == pytest.approx(2 * np.pi - sector, rel=1e-9)
    assert 2 * np.pi - sector == pytest.approx(2 * np.pi * (1 - np.sin(alpha)), rel=0.01)
    corners = corner_vertices(v, f)
    assert corners[apex] and corners.sum() == 1  # the rim is a 2-crease line, the base centre flat
    nv, _ = loop_subdivide(v, f)
    np.testing.assert_array_equal(nv[apex], v[apex])


def test_smooth_sphere_has_no_cone_points() -> None:
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=0.04)
    v, f = np.asarray(sphere.vertices), np.asarray(sphere.faces)
    assert not corner_vertices(v, f).any()
    defect = angle_defects(v, f)
    assert defect.sum() == pytest.approx(4 * np.pi)  # Gauss-Bonnet: 4 pi over 162 vertices, about 0.08 each
    assert np.abs(defect).max() < 0.15 * CORNER_DEFECT_RAD


def test_refined_coarse_cone_keeps_height_volume_and_com(tmp_path, caplog) -> None:
    r, h = 0.03, 0.08
    path = _save(trimesh.creation.cone(radius=r, height=h), tmp_path / "cone.stl")
    with caplog.at_level(logging.WARNING, logger="patchtree_jax.mesh"):
        mesh = load_mesh(path)
    assert mesh.n_vertices > 3000  # refined
    assert np.ptp(mesh.vertices[:, 2]) == pytest.approx(h, rel=1e-6)  # the apex stays (49 mm tall before)
    volume = np.pi * r**2 * h / 3
    # a 32-gon base has 0.64 % less area than the circle; Loop rounds the rim off by as much again
    assert mesh.mass == pytest.approx(DENSITY * volume, rel=0.03)  # -14.7 % before
    # COM at h/4 above the base (the file's base is z = 0): 0.13 mm off, 4.2 mm before
    assert mesh.com[2] == pytest.approx(h / 4, abs=5e-4)
    assert not any("refinement changed the volume" in line for line in mesh.repairs)
    assert not any("refinement changed the volume" in rec.getMessage() for rec in caplog.records)


def test_refinement_that_changes_the_volume_warns(tmp_path, caplog) -> None:
    # a 42-vertex sphere: Loop's limit surface lies well inside the facets (-12.8 %)
    path = _save(trimesh.creation.icosphere(subdivisions=1, radius=0.04), tmp_path / "ico1.stl")
    with caplog.at_level(logging.WARNING, logger="patchtree_jax.mesh"):
        mesh = load_mesh(path)
    warned = [line for line in mesh.repairs if "refinement changed the volume" in line]
    assert len(warned) == 1 and "--no-refine" in warned[0]
    assert any("refinement changed the volume" in rec.getMessage() for rec in caplog.records)
    unrefined = load_mesh(path, refine=None)
    assert not any("refinement changed the volume" in line for line in unrefined.repairs)


# --- 2. a hollow ball: the inner sphere wound inward is a cavity


def _two_spheres(inner_inward: bool, outer_inward: bool = False) -> trimesh.Trimesh:
    outer = trimesh.creation.icosphere(subdivisions=3, radius=0.04)
    inner = trimesh.creation.icosphere(subdivisions=3, radius=0.035)
    if inner_inward:
        inner.invert()
    if outer_inward:
        outer.invert()
    return trimesh.util.concatenate([outer, inner])


def _shell_reference(big: float, small: float) -> tuple[float, float]:
    mass = DENSITY * 4.0 / 3.0 * np.pi * (big**3 - small**3)
    rho = np.sqrt(0.4 * (big**5 - small**5) / (big**3 - small**3))  # I = 2/5 m (R^5 - r^5) / (R^3 - r^3)
    return mass, rho


@pytest.mark.parametrize("outer_inward", [False, True], ids=["as_drawn", "all_reversed"])
def test_hollow_ball_has_the_shells_mass_and_rho(tmp_path, outer_inward) -> None:
    path = _save(_two_spheres(inner_inward=not outer_inward, outer_inward=outer_inward), tmp_path / "h.stl")
    mesh = load_mesh(path)
    mass, rho = _shell_reference(0.04, 0.035)  # 0.0885 kg, 30.7 mm; the solid ball: 0.268 kg, 25.3 mm
    assert mesh.mass == pytest.approx(mass, rel=0.03)  # the facets and Loop take 1.7 % off
    assert mesh.rho == pytest.approx(rho, rel=0.02)
    assert np.linalg.norm(mesh.com) < 1e-6  # concentric
    assert any("is a cavity of body 0" in line for line in mesh.repairs)
    assert not any("enclosed by body" in line for line in mesh.repairs)
    # the inner surface is no contact surface: every vertex on the outer sphere
    radius = np.linalg.norm(mesh.vertices, axis=1)
    assert radius.min() > 0.0385
    assert mesh.is_watertight


def test_solid_inside_a_solid_is_still_dropped(tmp_path) -> None:
    path = _save(_two_spheres(inner_inward=False), tmp_path / "nested.stl")
    mesh = load_mesh(path)
    assert any("dropped body 1" in line and "enclosed by body 0" in line for line in mesh.repairs)
    assert not any("cavity" in line for line in mesh.repairs)
    assert mesh.mass == pytest.approx(DENSITY * 4 / 3 * np.pi * 0.04**3, rel=0.03)  # the solid ball


def test_mass_properties_subtract_a_cavity() -> None:
    outer = trimesh.creation.icosphere(subdivisions=4, radius=0.04)
    inner = trimesh.creation.icosphere(subdivisions=4, radius=0.02)
    inner.apply_translation([0.01, 0.0, 0.0])
    inner.invert()
    solid = mass_properties(np.asarray(outer.vertices), np.asarray(outer.faces))
    hollow = mass_properties(
        np.asarray(outer.vertices), np.asarray(outer.faces), cavity=(np.asarray(inner.vertices), inner.faces)
    )
    m_out, m_in = DENSITY * 4 / 3 * np.pi * 0.04**3, DENSITY * 4 / 3 * np.pi * 0.02**3
    assert hollow.mass == pytest.approx(m_out - m_in, rel=0.01)
    # the COM moves away from the hole: -m_in * 0.01 / (m_out - m_in)
    assert hollow.com[0] == pytest.approx(-m_in * 0.01 / (m_out - m_in), rel=0.02)
    assert hollow.mass < solid.mass


# --- 3. two closed cubes sharing an edge (four faces on it)


def _two_cubes(a: float = 0.04) -> trimesh.Trimesh:
    first = trimesh.creation.box(extents=[a] * 3)
    first.apply_translation([a / 2, a / 2, a / 2])
    second = trimesh.creation.box(extents=[a] * 3)
    second.apply_translation([-a / 2, -a / 2, a / 2])
    return trimesh.util.concatenate([first, second])


def test_oriented_boundary_cancels_on_a_shared_edge() -> None:
    cubes = _two_cubes()
    cubes.merge_vertices()
    f = np.asarray(cubes.faces)
    assert not is_closed(f, len(cubes.vertices))  # an edge used by four faces
    assert boundary_cancels(f, len(cubes.vertices))
    assert not boundary_cancels(f[1:], len(cubes.vertices))  # a hole


def test_two_cubes_sharing_an_edge_weigh_two_cubes(tmp_path) -> None:
    a = 0.04
    path = _save(_two_cubes(a), tmp_path / "cubes.stl")
    for refine in ("auto", None):
        mesh = load_mesh(path, refine=refine)
        assert mesh.mass == pytest.approx(2 * DENSITY * a**3, rel=1e-6)  # 0.192 (convex hull) before
        assert not any("convex hull" in line for line in mesh.repairs)
        # each cube a^2 / 6 about its own centre, moved a / sqrt(2) (x, y) off the pair's centre
        trace = 3 * a**2 / 6 + 2 * (a / 2) ** 2 * 2  # per unit mass: Ixx + Iyy + Izz
        assert mesh.rho == pytest.approx(np.sqrt(trace / 3), rel=1e-6)


# --- 4. the message on a clean low-poly mesh


def test_low_poly_message_names_faceting_too(tmp_path, caplog) -> None:
    path = _save(trimesh.creation.cone(radius=0.03, height=0.08), tmp_path / "cone.stl")
    with caplog.at_level(logging.WARNING, logger="patchtree_jax.mesh"):
        mesh = load_mesh(path, refine=None)
    line = next(line for line in mesh.repairs if "lay on creases" in line)
    assert "noisy" in line and "faceted" in line and "low-poly" in line
