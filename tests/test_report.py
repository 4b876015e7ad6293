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


def _unwritable_folder(tmp_path):
    """A folder no file can be created in (a read-only one of ours; as root, where permission bits do not
    bind, the kernel's /sys), or None."""
    import os
    import tempfile
    from pathlib import Path

    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    for folder in (locked, Path("/sys")):
        try:
            with tempfile.TemporaryFile(dir=folder):
                pass
        except OSError:
            return folder
    os.chmod(locked, 0o700)
    return None


def test_outputs_in_an_unwritable_folder_are_refused_before_any_work(tmp_path, monkeypatch, capsys):
    """report --out, shake --png and batch --out in a folder that cannot be written: one line naming the
    output, exit 2, before any planning or simulation. Before, report and shake ran the whole pipeline
    (2 minutes on the potato) and then failed with an internal PermissionError, batch after its first
    object."""
    import trimesh

    import patchtree_jax.sim.simulate as simulate

    folder = _unwritable_folder(tmp_path)
    if folder is None:
        pytest.skip("no unwritable folder on this machine")

    def no_work(*args, **kwargs):
        raise AssertionError("the pipeline ran before the output was checked")

    monkeypatch.setattr(simulate, "plan_and_simulate", no_work)
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    trimesh.creation.icosphere(subdivisions=2, radius=0.03).export(meshes / "ball.ply")
    commands = [
        (["report", "potato", "--out", str(folder / "report")], "report"),
        (["shake", "potato", "--png", str(folder / "shake.png")], "shake.png"),
        (["batch", str(meshes), "--out", str(folder / "results.jsonl"), "--workers", "1"], "results.jsonl"),
    ]
    for argv, name in commands:
        assert main([*argv, "--quiet"]) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "cannot write in" in err[0] and name in err[0], (argv, err)


def test_summary_names_why_a_grasp_was_not_executed_as_planned():
    """The summary's reason follows the simulation's numbers: a grasp within the slip distance whose
    planned finger carries no force did not slide (a reviewer's capsule: 1.6 mm, "(slid)")."""
    from patchtree_jax.report import _not_as_planned

    grasp = {"settle_displacement_mm": 1.6, "slip_distance_mm": 5.0, "unloaded_fingers": ["mfdistal"]}
    text = _not_as_planned(grasp)
    assert "slid" not in text and "mfdistal carries under a tenth" in text
    grasp = {"settle_displacement_mm": 6.2, "slip_distance_mm": 5.0, "unloaded_fingers": []}
    assert _not_as_planned(grasp) == "NOT as planned (slid over the 5 mm slip distance)"
    grasp["unloaded_fingers"] = ["ffdistal", "thdistal"]
    assert "slid over" in _not_as_planned(grasp) and "ffdistal, thdistal carry" in _not_as_planned(grasp)


def test_summary_gives_the_acceleration_at_the_slip_beside_the_held_peaks():
    """Two grasps that slip between the same two peaks of the shake ramp share their held extremes (the
    potato's report: [-6.59, 4.72] m/s² on y for d = 0.357 and d = 0.055); the acceleration at the slip
    tells them apart.  A grasp held to the end has none."""
    from patchtree_jax.report import _summary_rows

    plan = {"contacts": [{}] * 3, "n_leaves": 1, "tuples_total": 1, "tuples_tested": 1}
    plan |= {"fraction_tested": 1.0, "quality_g0": 0.3, "quality_gstar": 0.357}
    peaks = [-6.589, 4.725]
    shake = {
        "grasps": [
            {
                "label": label,
                "quality": quality,
                "axes": [
                    {"axis": "y", "max_held_accel": peaks, "dropped": dropped, "accel_at_slip": at_slip}
                ],
            }
            for label, quality, dropped, at_slip in [
                ("optimal", 0.357, False, 3.396),
                ("ordinary", 0.055, True, -3.766),
                ("held", 0.4, False, None),
            ]
        ]
    }
    rows = dict(_summary_rows(plan, shake))
    assert rows["optimal grasp (d = 0.3570)"] == "y: held -6.59 / 4.72 m/s², slipped at 3.40"
    assert rows["ordinary grasp (d = 0.0550)"] == "y: held -6.59 / 4.72 m/s², slipped at -3.77 (dropped)"
    assert rows["held grasp (d = 0.4000)"] == "y: held -6.59 / 4.72 m/s²"
