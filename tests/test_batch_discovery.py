"""``patchtree batch`` on a folder whose meshes are only in subfolders: the error names --recursive."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from patchtree_jax.batch import run_batch
from patchtree_jax.cli import main
from patchtree_jax.errors import ParameterError

sys.path.insert(0, str(Path(__file__).parent))
from batch_stand_ins import hang_if_slow  # noqa: E402  (workers import it by this name)

HINT = r"no mesh files in the folder itself, but 3 in 2 subfolders: pass --recursive \(recursive=True\)"


@pytest.fixture
def nested(tmp_path: Path) -> Path:
    """A folder with meshes only one and two levels down (and a file that is no mesh at the top)."""
    root = tmp_path / "dataset"
    (root / "mugs" / "tall").mkdir(parents=True)
    (root / "README.txt").write_text("not a mesh")
    for name in ("mugs/a.ply", "mugs/b.obj", "mugs/tall/c.stl"):
        (root / name).write_text("stand-in: never read")
    return root


def test_cli_says_the_meshes_are_in_subfolders(nested: Path, tmp_path: Path, capsys) -> None:
    assert main(["batch", str(nested), "--out", str(tmp_path / "x.jsonl")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--recursive" in err
    head = f"patchtree batch: error: {nested}: no mesh files in the folder itself, but 3 in 2 subfolders"
    assert err.startswith(head)
    assert not (tmp_path / "x.jsonl").exists()


def test_run_batch_hint_and_recursive_runs_them(nested: Path, tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match=HINT):
        run_batch(nested, tmp_path / "x.jsonl", workers=1, process_fn=hang_if_slow)
    summary = run_batch(nested, tmp_path / "x.jsonl", workers=1, recursive=True, process_fn=hang_if_slow)
    assert (summary.total, summary.ok) == (3, 3)


def test_a_folder_with_no_meshes_anywhere_gives_no_hint(tmp_path: Path) -> None:
    (tmp_path / "empty" / "sub").mkdir(parents=True)
    (tmp_path / "empty" / "sub" / "notes.txt").write_text("x")
    with pytest.raises(ParameterError, match=r"no mesh files \(\.obj") as caught:
        run_batch(tmp_path / "empty", tmp_path / "x.jsonl", workers=1, process_fn=hang_if_slow)
    assert "--recursive" not in str(caught.value)
    with pytest.raises(ParameterError, match=r"no mesh files \(\.obj"):  # recursive: nothing to hint at
        run_batch(tmp_path / "empty", tmp_path / "x.jsonl", recursive=True, process_fn=hang_if_slow)


def test_a_folder_that_does_not_exist_or_is_a_file_is_named_so(tmp_path: Path, capsys) -> None:
    mesh = tmp_path / "a.obj"
    mesh.write_text("v 0 0 0\n")
    for folder, says in ((tmp_path / "absent", "no such folder"), (mesh, "not a folder")):
        out = tmp_path / "r.jsonl"
        assert main(["batch", str(folder), "--out", str(out), "--quiet"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and f"{folder}: {says}" in err[0], err
        assert not out.exists()
