"""``patchtree report``: the folder it writes, and the folders it refuses to replace."""

from __future__ import annotations

import json

import pytest

from patchtree_jax.cli import main
from patchtree_jax.errors import ParameterError
from patchtree_jax.report import REPORT_FILES, check_report_folder


def test_report_refuses_folders_holding_the_users_files(tmp_path, monkeypatch):
    work = tmp_path / "work"
    (work / "keep").mkdir(parents=True)
    (work / "notes.txt").write_text("mine")
    (work / "keep" / "a.txt").write_text("mine too")
    monkeypatch.chdir(work)
    for out in (".", "..", str(work), "keep/.."):
        with pytest.raises(ParameterError, match="working folder or above it"):
            check_report_folder(out)
    with pytest.raises(ParameterError, match=r"not a report's \(a.txt\)"):
        check_report_folder("keep")
    previous = work / "old_report"
    previous.mkdir()
    for name in REPORT_FILES:
        (previous / name).write_text("x")
    assert check_report_folder("old_report") == previous  # a previous report may be replaced
    assert check_report_folder("new_report") == work / "new_report"
    (previous / "extra.csv").write_text("1")
    with pytest.raises(ParameterError, match="extra.csv"):
        check_report_folder(previous)
    # The CLI refuses before any planning, and leaves every file as it was.
    assert main(["report", "potato", "--out", ".", "--quiet"]) == 2
    assert (work / "notes.txt").read_text() == "mine" and (work / "keep" / "a.txt").read_text() == "mine too"


@pytest.mark.slow
def test_report_writes_the_folder_it_describes(tmp_path, capsys):
    out = tmp_path / "report"
    assert main(["report", "potato", "--out", str(out), "--json", "--quiet"]) == 0
    printed = json.loads(capsys.readouterr().out)
    names = {p.name for p in out.iterdir()}
    assert {
        "plan.json",
        "shake.json",
        "tree.png",
        "grasp.png",
        "shake.png",
        "summary.md",
        "index.html",
    } <= names
    assert names <= REPORT_FILES
    plan = json.loads((out / "plan.json").read_text())
    assert plan["quality_gstar"] >= plan["quality_g0"] > 0 and len(plan["contacts"]) == 3
    assert f"{plan['quality_gstar']:.4f}" in (out / "summary.md").read_text()
    assert printed
