"""The shared headless mesh picture helper."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from patchtree_jax.viz.mesh_plot import curvature_colors, render_mesh, symmetric_limit


def test_render_two_panels_with_overlays(tmp_path: Path) -> None:
    s = trimesh.creation.icosphere(3, radius=0.05)
    v, f = np.asarray(s.vertices), np.asarray(s.faces)
    colors, limit = curvature_colors(f, v[:, 2], vertex_area=np.ones(len(v)))
    assert colors.shape == (len(f), 4) and limit == pytest.approx(0.05 * 0.95, rel=0.06)
    calls: list[int] = []

    def with_index(ax, panel: int) -> None:
        calls.append(panel)
        ax.scatter(*v[0], color="k")

    out = tmp_path / "two.png"
    render_mesh(v, f, [colors, colors], ["a", "b"], out, overlay=with_index, colorbars=[(limit, "z"), None])
    assert calls == [0, 1]
    assert out.read_bytes()[:4] == b"\x89PNG"
    seen: list[object] = []
    render_mesh(v, f, [colors], ["one"], tmp_path / "one.png", overlay=lambda ax: seen.append(ax))
    assert len(seen) == 1


def test_render_rejects_wrong_colours_and_writes_nothing(tmp_path: Path) -> None:
    s = trimesh.creation.icosphere(1)
    out = tmp_path / "bad.png"
    with pytest.raises(ValueError, match="colours"):
        render_mesh(s.vertices, s.faces, [np.zeros((3, 4))], ["x"], out)
    assert not out.exists() and not list(tmp_path.iterdir())


def test_symmetric_limit_is_robust_to_outliers() -> None:
    values = np.concatenate([np.linspace(-1, 1, 1000), [1e6]])
    assert symmetric_limit(values) < 1.0
    assert symmetric_limit(np.zeros(5)) == 1.0


def test_grasp_picture_holds_the_cones_whole(tmp_path: Path) -> None:
    """Cones at the ends of a long bar reach past its bounding box: nothing may touch a panel's edge."""
    import matplotlib.image as mpimg

    from patchtree_jax.mesh.object_mesh import ObjectMesh
    from patchtree_jax.viz.contacts_plot import plot_grasp

    bar = trimesh.creation.box((0.2, 0.03, 0.03))
    mesh = ObjectMesh.from_arrays(bar.vertices, bar.faces)
    points = np.array([[0.1, 0.0, 0.0], [-0.1, 0.0, 0.0], [0.0, 0.015, 0.0]])
    normals = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    out = tmp_path / "grasp.png"
    plot_grasp(mesh, None, points, normals, 1.0, out)
    image = mpimg.imread(out)[..., :3]
    width = image.shape[1] // 2
    drawn = image.min(axis=2) < 0.95  # anything not white
    for left in (0, width):
        for column in (left, left + 1, left + width - 2, left + width - 1):
            assert not drawn[:, column].any(), f"something is cut off at column {column}"
        panel = drawn[:, left : left + width]
        assert panel.sum() > 2000  # the bar and its cones are there
    assert not drawn[:2].any() and not drawn[-2:].any()
