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


def _exit_code(argv: list[str]) -> int:
    """``main``'s code, or argparse's exit code for an argument it refuses."""
    try:
        return main(argv)
    except SystemExit as done:
        return int(done.code)


@pytest.mark.parametrize(
    ("args", "option"),
    [
        (["--delta-g", "0"], "--delta-g"),
        (["--delta-g", "pi/0"], "--delta-g"),
        (["--delta-g", "nan"], "--delta-g"),
        (["--delta-tau", "-0.01"], "--delta-tau"),
        (["--solid", "cube"], "--solid"),
        (["--kappa-max", "50"], "--kappa-max"),
        (["--delta-g", "-pi/5"], "--delta-g: must be a positive"),  # not "expected one argument"
        (["--zero-band", "-1"], "--zero-band"),
        (["--min-patch-area", "2"], "--min-patch-area"),
        (["--min-region-vertices", "0"], "--min-region-vertices"),
        (["--feature-scale", "-1"], "--feature-scale"),
    ],
)
def test_tree_command_bad_parameters_write_nothing(tmp_path, capsys, monkeypatch, args, option):
    """Refused when the arguments are parsed: one line naming the option, before any mesh is read."""
    import patchtree_jax.mesh

    def no_loading(*_args, **_kwargs):
        raise AssertionError("the mesh was loaded before the options were checked")

    monkeypatch.setattr(patchtree_jax.mesh, "load_mesh", no_loading)
    png = tmp_path / "t.png"
    rc = _exit_code(["tree", "sphere", *args, "--png", str(png)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "error" in err[0] and option in err[0], err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("command", ["tree", "plan"])
def test_a_negative_expression_can_follow_its_option(command):
    """``--kappa-max -pi/5`` as two arguments: argparse alone reads "-pi/5" as an unknown option."""
    from patchtree_jax.cli import _attach_negative_values, build_parser

    parser = build_parser()
    argv = [command, "sphere", "--kappa-max", "-pi/5", "--quiet"]
    args = parser.parse_args(_attach_negative_values(parser, argv))
    assert args.kappa_max == pytest.approx(-np.pi / 5, rel=1e-15)
    assert args.quiet


def test_tree_command_writes_all_of_its_files_or_none(tmp_path, capsys, monkeypatch):
    """--save, --png and --glb together: a picture that fails after the tree was saved leaves no new
    file and the old file at the --save path as it was (the outputs are moved in place together)."""
    import patchtree_jax.viz.patch_plot as patch_plot

    npz, png, glb = tmp_path / "t.npz", tmp_path / "t.png", tmp_path / "t.glb"
    npz.write_bytes(b"an earlier tree")

    def failing_picture(*_args, **_kwargs):
        raise RuntimeError("the picture failed")

    monkeypatch.setattr(patch_plot, "plot_patch_tree", failing_picture)
    argv = ["tree", "sphere", "--save", str(npz), "--png", str(png), "--glb", str(glb), "--quiet"]
    assert main(argv) == 1
    assert "the picture failed" in capsys.readouterr().err
    assert npz.read_bytes() == b"an earlier tree"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.npz"]  # no picture, no temporary files


def test_tree_command_output_beside_a_file_is_refused_before_any_work(tmp_path, capsys):
    not_a_folder = tmp_path / "mesh.obj"
    not_a_folder.write_text("v 0 0 0\n")
    rc = main(["tree", "sphere", "--png", str(not_a_folder / "t.png")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and f"output folder {not_a_folder} is not a folder" in err[0], err


def test_tree_command_missing_mesh(capsys, tmp_path):
    rc = main(["tree", str(tmp_path / "missing.obj")])
    assert rc == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_an_output_folder_that_cannot_be_written_is_refused_before_any_work(tmp_path, capsys, monkeypatch):
    """The folder is probed with a temporary file when the command starts (simulated refusal: root, who
    runs these tests, is not stopped by permission bits)."""
    import tempfile

    import patchtree_jax.mesh

    def refusing(*_args, **_kwargs):
        raise PermissionError(13, "Permission denied")

    def no_loading(*_args, **_kwargs):
        raise AssertionError("the mesh was loaded before the output folder was checked")

    monkeypatch.setattr(tempfile, "TemporaryFile", refusing)
    monkeypatch.setattr(patchtree_jax.mesh, "load_mesh", no_loading)
    target = tmp_path / "t.png"
    rc = main(["tree", "sphere", "--png", str(target)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and f"{target}: cannot write in {tmp_path} (Permission denied)" in err[0]


@pytest.mark.parametrize("command", ["inspect", "tree", "plan", "shake", "report", "batch"])
def test_every_command_that_reads_a_mesh_takes_no_refine(command, monkeypatch, capsys, tmp_path):
    """--no-refine reaches load_mesh as refine=None (the default: "auto") on every such command."""
    import patchtree_jax.mesh
    from patchtree_jax.errors import MeshError

    seen = []

    def recording(path, **kwargs):
        seen.append(kwargs.get("refine", "auto"))
        raise MeshError("stopped after the options", str(path))

    monkeypatch.setattr(patchtree_jax.mesh, "load_mesh", recording)  # every command imports it from there
    folder = tmp_path / "objects"
    folder.mkdir()
    (folder / "a.obj").write_text("v 0 0 0\n")
    mesh = str(folder) if command == "batch" else "sphere"
    for run, extra in enumerate(([], ["--no-refine"])):
        target = {
            "report": ["--out", str(tmp_path / f"rep{run}")],
            "batch": ["--out", str(tmp_path / f"{run}.jsonl")],
        }
        main([command, mesh, *target.get(command, []), *extra, "--quiet"])
    capsys.readouterr()
    assert seen == ["auto", None], seen


def test_an_unknown_option_is_named_with_its_command(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["tree", "sphere", "--frobnicate"])
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["patchtree tree: error: unrecognized arguments: --frobnicate (see patchtree tree --help)"]
