"""Pick an offscreen OpenGL platform for MuJoCo's renderer by what this machine can load.

MuJoCo reads ``MUJOCO_GL`` when it is imported, and PyOpenGL reads ``PYOPENGL_PLATFORM`` when it is
imported (by ``import mujoco`` for ``egl`` and ``osmesa``). A platform whose library does not load
makes ``import mujoco`` itself fail (PyOpenGL then holds ``None`` for the library: "'NoneType' object
has no attribute 'glGetError'"), and with it the simulation, not only the pictures; so does a
``MUJOCO_GL`` value MuJoCo does not accept. So, before mujoco is imported:

- ``MUJOCO_GL`` unset: it is set to the first platform whose libraries load (the one
  ``PYOPENGL_PLATFORM`` names first, if it names ``egl`` or ``osmesa``; then EGL: GPU drivers, or
  Mesa; then OSMesa: Debian's ``libosmesa6``), or left unset when none does;
- ``MUJOCO_GL`` set to ``egl`` or ``osmesa`` whose library does not load, or to a value MuJoCo rejects:
  another platform that loads is used instead, else ``MUJOCO_GL=disable`` (pictures of the hand are
  then skipped with a note; everything else works); either way a one-line note says so;
- any other ``MUJOCO_GL`` (``glfw``, ``glx``, ``disable``, ...) is left alone: those fail, if they do,
  only when a picture is drawn, and the picture is then skipped with the error.

"Loads" means ``dlopen`` succeeds for the names PyOpenGL tries (``libOSMesa.so``, ``libOSMesa.so.9``
... ``.0``): ``ctypes.util.find_library`` alone also reports a library listed in the linker cache
whose file is unreadable or broken.
"""

from __future__ import annotations

import ctypes
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

#: Per platform, groups of library names (PyOpenGL's short names): one name of every group must load.
#: EGL: ``libEGL`` and a GL library (PyOpenGL's EGL platform takes OpenGL, GL, else GLES).
_LIBRARIES: dict[str, tuple[tuple[str, ...], ...]] = {
    "egl": (("EGL",), ("OpenGL", "GL", "GLESv2", "GLESv1_CM")),
    "osmesa": (("OSMesa",),),
}
#: ``MUJOCO_GL`` values MuJoCo accepts on Linux besides ``egl``/``osmesa`` (left alone here).
_OTHER_VALID = frozenset("glfw glx enable enabled on true 1 disable disabled off false 0".split()) | {""}

#: Why pictures of the hand are off (``MUJOCO_GL=disable`` set here), or None.
_unavailable_reason: str | None = None
#: The note of the last :func:`choose_offscreen_gl`, or None.
_note: str | None = None


def library_loads(name: str) -> bool:
    """Whether ``lib<name>.so`` (or ``.so.9`` ... ``.so.0``) can be loaded, as PyOpenGL loads it on Linux."""
    for filename in [f"lib{name}.so"] + [f"lib{name}.so.{i}" for i in reversed(range(10))]:
        try:
            ctypes.CDLL(filename)
        except OSError:
            continue
        return True
    return False


def _missing(platform: str, loads: Callable[[str], bool] | None = None) -> str:
    """The first library of ``platform`` that does not load, for notes (``libOSMesa.so``, ``libEGL.so``)."""
    loads = loads or library_loads
    groups = [g for g in _LIBRARIES[platform] if not any(loads(name) for name in g)] or _LIBRARIES[platform]
    return " or ".join(f"lib{name}.so" for name in groups[0])  # the first missing: libEGL before GL


def platform_loads(platform: str, loads: Callable[[str], bool] | None = None) -> bool:
    """Whether every library ``platform`` (``"egl"``, ``"osmesa"``) needs loads on this machine."""
    loads = loads or library_loads
    return all(any(loads(name) for name in group) for group in _LIBRARIES[platform])


def offscreen_gl_platform(
    prefer: tuple[str, ...] = ("egl", "osmesa"), loads: Callable[[str], bool] | None = None
) -> str | None:
    """The first platform of ``prefer`` (``"egl"``, ``"osmesa"``) whose libraries load, or None."""
    return next((p for p in prefer if platform_loads(p, loads)), None)


@dataclass(frozen=True)
class GLChoice:
    """What :func:`resolve_offscreen_gl` decided.

    Attributes:
        platform: the ``MUJOCO_GL`` in force afterwards (None: left unset).
        set_env: environment variables to set (``MUJOCO_GL``, ``PYOPENGL_PLATFORM``).
        note: one line for the user when their ``MUJOCO_GL`` could not be honoured, else None.
        unavailable: why hand pictures are off, when ``MUJOCO_GL=disable`` was chosen here, else None.
    """

    platform: str | None
    set_env: dict[str, str] = field(default_factory=dict)
    note: str | None = None
    unavailable: str | None = None


def resolve_offscreen_gl(
    environ: Mapping[str, str],
    prefer: tuple[str, ...] = ("egl", "osmesa"),
    loads: Callable[[str], bool] | None = None,
) -> GLChoice:
    """Decide ``MUJOCO_GL``/``PYOPENGL_PLATFORM`` from ``environ`` and what loads (see the module doc).

    ``loads(name) -> bool`` says whether a library loads (default :func:`library_loads`); pure otherwise.
    """
    pyopengl = environ.get("PYOPENGL_PLATFORM", "").strip().lower()
    if "MUJOCO_GL" not in environ:
        order = ((pyopengl,) if pyopengl in _LIBRARIES else ()) + tuple(p for p in prefer if p != pyopengl)
        platform = offscreen_gl_platform(order, loads)
        if platform is None:
            return GLChoice(None)
        env = {"MUJOCO_GL": platform}
        if not pyopengl:
            env["PYOPENGL_PLATFORM"] = platform
        elif pyopengl in _LIBRARIES and platform != pyopengl:  # PyOpenGL's platform would not load
            env["PYOPENGL_PLATFORM"] = platform
            note = (
                f"PYOPENGL_PLATFORM={environ['PYOPENGL_PLATFORM']} but {_missing(pyopengl, loads)} cannot be "
                f"loaded; pictures of the hand use {platform} instead"
            )
            return GLChoice(platform, env, note)
        return GLChoice(platform, env)
    raw = environ["MUJOCO_GL"]
    requested = raw.strip().lower()
    if requested in _LIBRARIES:
        if platform_loads(requested, loads):
            return GLChoice(raw)
        problem = f"MUJOCO_GL={raw} but {_missing(requested, loads)} cannot be loaded"
    elif requested in _OTHER_VALID:
        return GLChoice(raw)
    else:
        problem = f"MUJOCO_GL={raw} is not a value MuJoCo accepts (egl, osmesa, glfw, glx, disable)"
    fallback = offscreen_gl_platform(tuple(p for p in prefer if p != requested), loads)
    if fallback is not None:
        return GLChoice(
            fallback,
            {"MUJOCO_GL": fallback, "PYOPENGL_PLATFORM": fallback},
            f"{problem}; pictures of the hand use {fallback} instead",
        )
    reason = f"{problem}, and no offscreen OpenGL library (EGL, OSMesa) loads"
    return GLChoice(
        "disable", {"MUJOCO_GL": "disable"}, f"{reason}: pictures of the hand are skipped", reason
    )


def choose_offscreen_gl(prefer: tuple[str, ...] = ("egl", "osmesa")) -> str | None:
    """Settle ``MUJOCO_GL``/``PYOPENGL_PLATFORM`` in ``os.environ`` before mujoco is imported (see the
    module doc); returns the ``MUJOCO_GL`` in force (None: unset). The note, if any, is :func:`gl_note`."""
    global _note, _unavailable_reason
    choice = resolve_offscreen_gl(os.environ, prefer)
    os.environ.update(choice.set_env)
    _note = choice.note
    if choice.unavailable is not None or "MUJOCO_GL" in choice.set_env:
        _unavailable_reason = choice.unavailable
    return choice.platform


def gl_note() -> str | None:
    """The one-line note of the last :func:`choose_offscreen_gl` (a ``MUJOCO_GL`` not honoured), or None."""
    return _note


def offscreen_gl_unavailable() -> str | None:
    """Why pictures of the hand are off in this process (``MUJOCO_GL=disable`` set by
    :func:`choose_offscreen_gl` for lack of a library), or None."""
    if _unavailable_reason is not None and os.environ.get("MUJOCO_GL") == "disable":
        return _unavailable_reason
    return None
