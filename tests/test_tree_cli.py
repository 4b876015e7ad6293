"""``patchtree tree``: JSON fields, picture and GLB outputs, bad input gives one line and no files."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from patchtree_jax.cli import main


def test_tree_command_json_png_glb_npz(tmp_path, capsys):
    png, glb, npz = tmp_path / "t.png", tmp_path / "t.glb", tmp_path / "t.npz"
    rc = main(
        [
            "tree",
            "sphere",
            "--delta-g",
            "pi/5",
            "--delta-tau",
            "0.01",
            "--json",
            "--png",
            str(png),
            "--glb",
            str(glb),
            "--save",
            str(npz),
        ]
    )
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("n_vertices", "height", "n_leaves", "n_nodes", "monotone", "build_seconds"):
        assert key in out
    assert out["monotone"] == {"convex": 1, "concave": 0, "developable": 0, "saddle": 0}
    assert out["params"]["delta_g"] == pytest.approx(np.pi / 5)
    assert png.stat().st_size > 1000 and png.read_bytes()[:4] == b"\x89PNG"
    scene = trimesh.load(glb)
    geom = next(iter(scene.geometry.values()))
    assert geom.faces.shape[0] > 0
    from patchtree_jax.tree import PatchTree

    assert PatchTree.load(npz).n_leaves == out["n_leaves"]


@pytest.mark.parametrize(
    "args",
    [
        ["--delta-g", "0"],
        ["--delta-tau", "-0.01"],
        ["--solid", "cube"],
        ["--kappa-max", "50"],
    ],
)
def test_tree_command_bad_parameters_write_nothing(tmp_path, capsys, args):
    png = tmp_path / "t.png"
    rc = main(["tree", "sphere", *args, "--png", str(png)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "error" in err[0]
    assert list(tmp_path.iterdir()) == []


def test_tree_command_missing_mesh(capsys, tmp_path):
    rc = main(["tree", str(tmp_path / "missing.obj")])
    assert rc == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
