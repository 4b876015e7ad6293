"""``patchtree shake``: JSON contract with a given grasp, and bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from patchtree_jax.cli import main
from patchtree_jax.sim.demo_grasp import closed_hand_sphere_grasp, sphere_scene


def demo_plan_json(grasp) -> dict:
    """A plan file's content for a demo grasp (``closed_hand_sphere_grasp``): contacts and hand solution."""
    return {
        "quality_gstar": 0.2,
        "mu": 0.5,
        "contacts": [
            {"vertex": -1, "point": p.tolist(), "normal": n.tolist(), "leaf": -1}
            for p, n in zip(grasp.points, grasp.normals, strict=True)
        ],
        "hand": {
            "feasible": True,
            "fingers": list(grasp.hand.fingers),
            "qpos": grasp.hand.qpos,
            "object_pose": {
                "pos": grasp.hand.object_pos.tolist(),
                "quat": grasp.hand.object_quat_wxyz.tolist(),
            },
        },
    }


@pytest.fixture(scope="module")
def sphere_plan(tmp_path_factory):
    folder = tmp_path_factory.mktemp("shake")
    mesh_path = folder / "sphere.ply"
    trimesh.creation.icosphere(subdivisions=3, radius=0.03).export(mesh_path)
    grasp = closed_hand_sphere_grasp(sphere_scene(0.03, 0.1))
    plan = demo_plan_json(grasp)
    plan_path = folder / "plan.json"
    plan_path.write_text(json.dumps(plan))
    return mesh_path, plan_path, folder


def test_shake_json_with_given_grasp(sphere_plan, capsys):
    mesh_path, plan_path, folder = sphere_plan
    png = folder / "shake.png"
    argv = [
        "shake",
        str(mesh_path),
        "--grasp",
        str(plan_path),
        "--no-ordinary",
        "--quick",
        "--backend",
        "mujoco",
        "--devices",
        "1",  # one device is any backend's (more are refused below: MJX only)
    ]
    code = main([*argv, "--json", "--png", str(png)])
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    assert out["backend"] == "mujoco" and out["axes"] == ["y", "z"]
    (grasp,) = out["grasps"]
    assert grasp["label"] == "optimal" and grasp["quality"] == pytest.approx(0.2)
    assert [a["axis"] for a in grasp["axes"]] == ["y", "z"]
    for axis in grasp["axes"]:
        lo, hi = axis["max_held_accel"]
        assert lo <= 0 <= hi and isinstance(axis["dropped"], bool)
    forces = grasp["max_resisted_force"]
    assert len(forces) == 6
    assert all(np.isclose(np.linalg.norm(f["direction"]), 1.0) and f["force"] >= 0 for f in forces)
    assert max(f["force"] for f in forces) > 0
    assert isinstance(grasp["six_direction_success"], bool)
    assert png.stat().st_size > 10_000
    # the default grip: 2 weight / mu of total normal force (the sphere of 0.1 kg, mu 0.5)
    weight = out["object_mass"] * 9.81
    assert out["grip"]["total_normal_force"] == pytest.approx(2 * weight / 0.5, rel=1e-3)
    commanded = grasp["contact_forces"]["commanded_normal"]
    assert sum(commanded) == pytest.approx(out["grip"]["total_normal_force"], rel=1e-6)


def test_shake_bad_input(sphere_plan, tmp_path, capsys):
    mesh_path, _, _ = sphere_plan
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    assert main(["shake", str(mesh_path), "--grasp", str(bad), "--json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.json" in err[0]
    assert main(["shake", str(mesh_path), "--grasp", str(bad), "--squeeze", "0.5", "--json"]) == 2
    assert main(["shake", str(tmp_path / "missing.obj"), "--json"]) == 2
    _, plan_path, _ = sphere_plan
    capsys.readouterr()
    refusals = [
        (["--mu", "0.3"], "made with mu = 0.5"),
        (["--mu", "-1"], "--mu must be"),
        (["--grip-force", "0"], "--grip-force must be"),
        (["--scale", "-2"], "--scale must be"),
        (["--devices", "2"], "needs --backend mjx"),
        (["--devices", "0"], "--devices must be a positive"),
    ]
    for extra, says in refusals:
        assert main(["shake", str(mesh_path), "--grasp", str(plan_path), "--quick", *extra, "--json"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and says in err[0], (extra, err)
    with pytest.raises(SystemExit) as stop:  # argument errors are one line too
        main(["shake", str(mesh_path), "--grip-force", "3", "--squeeze", "2"])
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not allowed with" in err[0]
    with pytest.raises(SystemExit) as stop:
        main(["shake", str(mesh_path), "--hand-candidates", "0", "--json"])
    assert stop.value.code == 2
    assert "--hand-candidates: must be positive" in capsys.readouterr().err


def test_mjx_import_notices_about_the_absent_warp_backend_are_dropped() -> None:
    """mujoco.mjx prints "Failed to import warp: ..." on stdout where NVIDIA Warp is absent; the
    project's import drops exactly those notices (checked in fresh interpreters: the notice is printed
    only at the first import)."""
    import subprocess
    import sys

    plain = subprocess.run([sys.executable, "-c", "import mujoco.mjx"], capture_output=True, text=True)
    if "Failed to import warp" not in plain.stdout:
        pytest.skip("this mujoco-mjx prints no notice here (Warp installed, or a newer wheel)")
    ours = subprocess.run(
        [sys.executable, "-c", "from patchtree_jax._mjx import import_mjx; print(import_mjx().__name__)"],
        capture_output=True,
        text=True,
    )
    assert ours.returncode == 0 and ours.stdout.strip() == "mujoco.mjx"
    assert "Failed to import" not in ours.stdout + ours.stderr


def test_shake_refuses_a_plan_of_another_mesh_and_damaged_poses(sphere_plan, tmp_path, capsys):
    mesh_path, plan_path, _ = sphere_plan
    plan = json.loads(plan_path.read_text())
    other = tmp_path / "big_sphere.ply"
    trimesh.creation.icosphere(subdivisions=3, radius=0.06).export(other)  # contacts 3 cm inside it
    assert main(["shake", str(other), "--grasp", str(plan_path), "--json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "off the surface of" in err[0] and "plan.json" in err[0]
    assert main(["shake", str(mesh_path), "--grasp", str(plan_path), "--fingers", "4", "--json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--fingers asks for 4" in err[0]
    for field, value, message in (
        ("quat", [0.0, 0.0, 0.0, 0.0], "not a rotation"),
        ("pos", [float("nan"), 0.0, 0.0], "NaN or infinite"),
    ):
        damaged = json.loads(json.dumps(plan))
        damaged["hand"]["object_pose"][field] = value
        path = tmp_path / f"damaged_{field}.json"
        path.write_text(json.dumps(damaged))
        assert main(["shake", str(mesh_path), "--grasp", str(path), "--json"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0] and path.name in err[0]


def test_shake_refuses_hand_solutions_the_hand_cannot_take(sphere_plan, tmp_path, capsys):
    """A --grasp plan whose hand solution is not one the Shadow Hand model can take is refused in one line
    naming the file, before any simulation: before, an out-of-range joint or a finger on two contacts was
    simulated silently, and an unknown finger, a zero normal or a qpos list were internal errors."""
    import mujoco

    from patchtree_jax.hand.model import load_shadow_hand

    mesh_path, plan_path, _ = sphere_plan
    plan = json.loads(plan_path.read_text())
    model = load_shadow_hand()
    lo, hi = model.jnt_range[model.joint("rh_FFJ3").id]  # MuJoCo's own limits of the joint
    assert model.jnt_type[model.joint("rh_FFJ3").id] == mujoco.mjtJoint.mjJNT_HINGE

    def damaged(name, edit):
        data = json.loads(json.dumps(plan))
        edit(data)
        path = tmp_path / f"{name}.json"
        path.write_text(json.dumps(data))
        return path

    cases = [
        ("beyond_limit", lambda d: d["hand"]["qpos"].update(rh_FFJ3=float(hi) + 0.05), "outside its range"),
        ("below_limit", lambda d: d["hand"]["qpos"].update(rh_FFJ3=float(lo) - 0.05), "outside its range"),
        ("not_feasible", lambda d: d["hand"].update(feasible=False), "not feasible"),
        ("unknown_finger", lambda d: d["hand"]["fingers"].__setitem__(0, "rh_xxdistal"), "unknown fingers"),
        (
            "one_finger_twice",
            lambda d: d["hand"]["fingers"].__setitem__(1, d["hand"]["fingers"][0]),
            "more than one",
        ),
        ("missing_joint", lambda d: d["hand"]["qpos"].pop("rh_FFJ3"), "missing ['rh_FFJ3']"),
        (
            "qpos_list",
            lambda d: d["hand"].update(qpos=list(d["hand"]["qpos"].values())),
            "not a readable plan",
        ),
        ("zero_normal", lambda d: d["contacts"][0].update(normal=[0.0, 0.0, 0.0]), "normal is zero"),
        ("no_grasp", lambda d: d.update(grasp_found=False, contacts=[], hand=None), "found no force-closure"),
    ]
    for name, edit, says in cases:
        path = damaged(name, edit)
        assert main(["shake", str(mesh_path), "--grasp", str(path), "--quick", "--json"]) == 2, name
        captured = capsys.readouterr()
        err = captured.err.strip().splitlines()
        assert len(err) == 1 and says in err[0] and path.name in err[0], (name, err)
        assert "internal error" not in err[0] and captured.out == ""
