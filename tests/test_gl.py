"""The offscreen GL choice (``patchtree_jax._gl``): a ``MUJOCO_GL`` whose library does not load is replaced
(another platform, else ``disable``) with a note, before mujoco is imported, so that the simulation runs.

The decision is tested with a stand-in for the library check; the real thing in a private mount namespace
(``unshare``) where the GL libraries' files are covered by /dev/null, so that dlopen fails as on a
machine without them (skipped where unprivileged namespaces are not allowed).
"""

from __future__ import annotations

import glob
import json
import os
import shutil
import subprocess
import sys
import textwrap
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

from patchtree_jax import _gl
from patchtree_jax._gl import (
    choose_offscreen_gl,
    gl_note,
    library_loads,
    offscreen_gl_unavailable,
    resolve_offscreen_gl,
)
from patchtree_jax.cli import main
from patchtree_jax.errors import HandError

ALL = {"EGL", "OpenGL", "GL", "GLESv2", "GLESv1_CM", "OSMesa"}


def loads_only(*present: str):
    return lambda name: name in present


@pytest.mark.parametrize(
    ("environ", "present", "platform", "set_env", "note"),
    [
        # unset: the first platform that loads; PyOpenGL's too
        ({}, ALL, "egl", {"MUJOCO_GL": "egl", "PYOPENGL_PLATFORM": "egl"}, None),
        ({}, {"OSMesa"}, "osmesa", {"MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "osmesa"}, None),
        ({}, set(), None, {}, None),
        ({"PYOPENGL_PLATFORM": "osmesa"}, ALL, "osmesa", {"MUJOCO_GL": "osmesa"}, None),
        # the README's setting on a machine without libOSMesa: EGL instead, said
        (
            {"MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "osmesa"},
            ALL - {"OSMesa"},
            "egl",
            {"MUJOCO_GL": "egl", "PYOPENGL_PLATFORM": "egl"},
            "MUJOCO_GL=osmesa but libOSMesa.so cannot be loaded; pictures of the hand use egl instead",
        ),
        (
            {"PYOPENGL_PLATFORM": "osmesa"},
            ALL - {"OSMesa"},
            "egl",
            {"MUJOCO_GL": "egl", "PYOPENGL_PLATFORM": "egl"},
            "PYOPENGL_PLATFORM=osmesa but libOSMesa.so cannot be loaded; pictures of the hand use egl "
            "instead",
        ),
        # nothing loads: pictures off, simulation on
        (
            {"MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "osmesa"},
            {"GL"},
            "disable",
            {"MUJOCO_GL": "disable"},
            "MUJOCO_GL=osmesa but libOSMesa.so cannot be loaded, and no offscreen OpenGL library "
            "(EGL, OSMesa) loads: pictures of the hand are skipped",
        ),
        (
            {"MUJOCO_GL": "egl"},
            {"OSMesa"},
            "osmesa",
            {"MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "osmesa"},
            "MUJOCO_GL=egl but libEGL.so cannot be loaded; pictures of the hand use osmesa instead",
        ),
        (  # EGL without any GL library is no EGL platform (PyOpenGL's EGL needs one)
            {"MUJOCO_GL": "egl"},
            {"EGL"},
            "disable",
            {"MUJOCO_GL": "disable"},
            "MUJOCO_GL=egl but libOpenGL.so or libGL.so or libGLESv2.so or libGLESv1_CM.so cannot be loaded, "
            "and no offscreen OpenGL library (EGL, OSMesa) loads: pictures of the hand are skipped",
        ),
        # a value MuJoCo rejects at import
        (
            {"MUJOCO_GL": "nonsense"},
            ALL,
            "egl",
            {"MUJOCO_GL": "egl", "PYOPENGL_PLATFORM": "egl"},
            "MUJOCO_GL=nonsense is not a value MuJoCo accepts (egl, osmesa, glfw, glx, disable); pictures of "
            "the hand use egl instead",
        ),
        # honoured as given
        ({"MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "osmesa"}, ALL, "osmesa", {}, None),
        ({"MUJOCO_GL": "EGL"}, ALL, "EGL", {}, None),
        ({"MUJOCO_GL": "disable"}, set(), "disable", {}, None),
        ({"MUJOCO_GL": "glfw"}, set(), "glfw", {}, None),
    ],
)
def test_resolve_offscreen_gl(environ, present, platform, set_env, note):
    choice = resolve_offscreen_gl(environ, loads=loads_only(*present))
    assert (choice.platform, choice.set_env, choice.note) == (platform, set_env, note)
    assert (choice.unavailable is not None) == (platform == "disable" and note is not None)


def test_resolve_keeps_the_preferred_order():
    choice = resolve_offscreen_gl({}, prefer=("osmesa", "egl"), loads=loads_only(*ALL))
    assert choice.platform == "osmesa"


def test_library_loads_tries_the_names_pyopengl_loads(monkeypatch):
    tried = []

    def fake_cdll(name, *args, **kwargs):
        tried.append(name)
        raise OSError(f"{name}: cannot open shared object file")

    monkeypatch.setattr(_gl.ctypes, "CDLL", fake_cdll)
    assert library_loads("OSMesa") is False
    assert tried == ["libOSMesa.so"] + [f"libOSMesa.so.{i}" for i in range(9, -1, -1)]
    monkeypatch.setattr(
        _gl.ctypes, "CDLL", lambda name, *a, **k: name if name == "libOSMesa.so.8" else fake_cdll(name)
    )
    assert library_loads("OSMesa") is True


@pytest.fixture
def gl_state(monkeypatch):
    """os.environ and the module's note restored after the test."""
    for key in ("MUJOCO_GL", "PYOPENGL_PLATFORM"):
        monkeypatch.setenv(key, "placeholder")
        monkeypatch.delenv(key)
    monkeypatch.setattr(_gl, "_note", None)
    monkeypatch.setattr(_gl, "_unavailable_reason", None)
    return monkeypatch


def test_choose_offscreen_gl_disables_pictures_when_nothing_loads(gl_state):
    gl_state.setenv("MUJOCO_GL", "osmesa")
    gl_state.setenv("PYOPENGL_PLATFORM", "osmesa")
    gl_state.setattr(_gl, "library_loads", loads_only("GL"))
    assert choose_offscreen_gl() == "disable"
    assert os.environ["MUJOCO_GL"] == "disable"
    assert "libOSMesa.so cannot be loaded" in gl_note()
    assert offscreen_gl_unavailable().startswith("MUJOCO_GL=osmesa but libOSMesa.so cannot be loaded")
    assert choose_offscreen_gl() == "disable"  # a second call (e.g. the test's conftest, then main) keeps it
    assert offscreen_gl_unavailable() is not None


def test_hand_picture_says_why_it_is_skipped(gl_state):
    from patchtree_jax.viz.hand_render import render_hand_grasp

    gl_state.setenv("MUJOCO_GL", "egl")
    gl_state.setattr(_gl, "library_loads", loads_only())
    choose_offscreen_gl()
    with pytest.raises(HandError, match="offscreen rendering unavailable: MUJOCO_GL=egl but libEGL.so"):
        render_hand_grasp(None, np.zeros((3, 3)), np.zeros((1, 3), int), "never.png")


@pytest.mark.parametrize("quiet", [False, True])
def test_cli_says_the_note_once_on_stderr(gl_state, capsys, quiet):
    gl_state.setenv("MUJOCO_GL", "osmesa")
    gl_state.setenv("PYOPENGL_PLATFORM", "osmesa")
    gl_state.setattr(_gl, "library_loads", lambda name: name != "OSMesa")
    assert main(["inspect", "pebble", "--json", *(["--quiet"] if quiet else [])]) == 0
    captured = capsys.readouterr()
    json.loads(captured.out)  # stdout: the JSON object alone
    note = (
        "patchtree inspect: note: MUJOCO_GL=osmesa but libOSMesa.so cannot be loaded; pictures of the hand "
        "use egl instead"
    )
    assert captured.err.count(note) == (0 if quiet else 1)
    assert os.environ["MUJOCO_GL"] == os.environ["PYOPENGL_PLATFORM"] == "egl"


# --- the real thing: libraries made unloadable in a private mount namespace -------------------------

LIB_DIRS = ["/lib", "/usr/lib", "/lib64", "/usr/lib64", "/usr/local/lib"]


def _library_files(name: str) -> list[str]:
    """The real files of lib<name>.so* in the usual library folders and LD_LIBRARY_PATH."""
    folders = LIB_DIRS + [f"{d}/*-linux-gnu" for d in LIB_DIRS]
    folders += [p for p in os.environ.get("LD_LIBRARY_PATH", "").split(":") if p]
    found = {os.path.realpath(f) for d in folders for f in glob.glob(f"{d}/lib{name}.so*")}
    return sorted(f for f in found if os.path.isfile(f))


def _run_without(libraries: list[str], env: dict[str, str], argv: list[str], timeout: float = 300):
    """Run argv where the files of ``libraries`` are covered by /dev/null (dlopen fails on them); skip
    where that cannot be arranged (no unshare, namespaces refused, or a copy elsewhere still loads)."""
    if sys.platform != "linux" or shutil.which("unshare") is None:
        pytest.skip("needs Linux and unshare")
    files = [f for name in libraries for f in _library_files(name)]
    mounts = "".join(f"mount --bind /dev/null '{f}' && " for f in files)
    full_env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")} | env

    def in_namespace(command: list[str], limit: float) -> subprocess.CompletedProcess:
        script = f'{mounts}exec "$@"'
        return subprocess.run(
            ["unshare", "-rm", "sh", "-c", script, "sh", *command],
            capture_output=True, text=True, env=full_env, timeout=limit,
        )  # fmt: skip

    probe = (
        "import sys; from patchtree_jax._gl import library_loads as f; sys.exit(any(map(f, sys.argv[1:])))"
    )
    checked = in_namespace([sys.executable, "-c", probe, *libraries], 60)
    if checked.returncode != 0:
        pytest.skip(
            f"cannot make {libraries} unloadable here: {checked.stderr.strip()[-300:] or 'a copy loads'}"
        )
    try:
        return in_namespace(argv, timeout)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{argv} ran past {timeout} s")


CHECK = textwrap.dedent(
    """
    import json, os, sys, numpy as np, trimesh
    from patchtree_jax._gl import choose_offscreen_gl, gl_note
    if sys.argv[1] == "fixed":
        choose_offscreen_gl()
    import mujoco  # failed here before the fix: 'NoneType' object has no attribute 'glGetError'
    from patchtree_jax.errors import HandError
    from patchtree_jax.hand import HandSolution, hand_info
    from patchtree_jax.viz.hand_render import render_hand_grasp
    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><freejoint/><geom size='.1'/></body></worldbody></mujoco>")
    data = mujoco.MjData(model)
    for _ in range(10):
        mujoco.mj_step(model, data)
    info = hand_info()
    sol = HandSolution(feasible=True, fingers=("rh_thdistal", "rh_ffdistal", "rh_mfdistal"),
        qpos={n: float(v) for n, v in zip(info.joint_names, info.q_nominal)}, qpos_array=info.q_nominal,
        object_pos=np.array([0.36, -0.02, 0.07]), object_quat_wxyz=np.array([1.0, 0, 0, 0]),
        fingertip_error_mm=np.zeros(3), normal_error_deg=np.zeros(3), penetration_mm=0.0, assignments_tried=1)
    sphere = trimesh.creation.icosphere(subdivisions=1, radius=0.03)
    try:
        render_hand_grasp(sol, sphere.vertices, sphere.faces, sys.argv[2], width=64, height=48)
        picture = "written"
    except HandError as exc:
        picture = str(exc)
    print(json.dumps({"MUJOCO_GL": os.environ.get("MUJOCO_GL"), "note": gl_note(),
                      "fell": float(data.qpos[2]), "picture": picture}))
    """
)


def _check(tmp_path: Path, libraries: list[str], fixed: bool):
    argv = [sys.executable, "-c", CHECK, "fixed" if fixed else "unfixed", str(tmp_path / "hand.png")]
    return _run_without(libraries, {"MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "osmesa"}, argv)


def test_without_osmesa_import_of_mujoco_used_to_fail(tmp_path):
    """The namespace reproduces the reviewer's machine, without ``choose_offscreen_gl``. With PyOpenGL 3,
    mujoco's import fails there. PyOpenGL 4 (2026-12) resolves OSMesa's functions lazily: the import and
    the simulation pass, and only the picture fails, since MUJOCO_GL stays at the unloadable osmesa."""
    proc = _check(tmp_path, ["OSMesa"], fixed=False)
    if int(metadata.version("PyOpenGL").split(".")[0]) < 4:
        assert proc.returncode != 0
        assert "'NoneType' object has no attribute 'glGetError'" in proc.stderr
        return
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["fell"] < 0 and out["MUJOCO_GL"] == "osmesa"
    assert out["picture"].startswith("offscreen rendering unavailable"), out["picture"]


def test_without_osmesa_the_simulation_runs_and_the_picture_uses_egl(tmp_path):
    proc = _check(tmp_path, ["OSMesa"], fixed=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["fell"] < 0  # the free body fell: mujoco imported and stepped
    assert out["note"].startswith("MUJOCO_GL=osmesa but libOSMesa.so cannot be loaded")
    if library_loads("EGL"):
        assert out["MUJOCO_GL"] == "egl"
        # EGL loads but may still find no display device on some machines: then the reason is given
        assert out["picture"] == "written" or out["picture"].startswith("offscreen rendering unavailable")
    else:
        assert out["MUJOCO_GL"] == "disable"


def test_without_any_gl_library_the_simulation_runs_and_the_picture_is_skipped(tmp_path):
    proc = _check(tmp_path, ["OSMesa", "EGL"], fixed=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["fell"] < 0 and out["MUJOCO_GL"] == "disable"
    assert out["picture"] == (
        "offscreen rendering unavailable: MUJOCO_GL=osmesa but libOSMesa.so cannot be loaded, and no "
        "offscreen OpenGL library (EGL, OSMesa) loads"
    )


@pytest.mark.slow
def test_cli_shake_without_any_gl_library(tmp_path):
    """The reviewer's command, with neither OSMesa nor EGL loadable (minutes: the real shake test)."""
    proc = _run_without(
        ["OSMesa", "EGL"],
        {"MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "osmesa"},
        [sys.executable, "-m", "patchtree_jax.cli", "shake", "potato", "--quick", "--json"],
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "pictures of the hand are skipped" in proc.stderr
    assert json.loads(proc.stdout)["grasps"]
