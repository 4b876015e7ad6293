"""Pick an offscreen OpenGL platform for MuJoCo's renderer by what this machine has installed.

MuJoCo reads ``MUJOCO_GL`` when it is imported; a value naming a library that is absent makes
``import mujoco`` fail. So the variable is set only when unset, and only to a platform whose library
is found: EGL (GPU drivers, or Mesa), else OSMesa (Debian's ``libosmesa6``), else nothing (pictures
of the hand are then skipped with a note; everything else works).
"""

from __future__ import annotations

import ctypes.util
import os

_LIBRARIES = {"egl": "EGL", "osmesa": "OSMesa"}


def offscreen_gl_platform(prefer: tuple[str, ...] = ("egl", "osmesa")) -> str | None:
    """The first platform of ``prefer`` (``"egl"``, ``"osmesa"``) whose library this machine has, or None."""
    return next((p for p in prefer if ctypes.util.find_library(_LIBRARIES[p])), None)


def choose_offscreen_gl(prefer: tuple[str, ...] = ("egl", "osmesa")) -> str | None:
    """Set ``MUJOCO_GL``/``PYOPENGL_PLATFORM`` if unset and a platform exists; returns the one in force."""
    if "MUJOCO_GL" in os.environ:
        return os.environ["MUJOCO_GL"]
    platform = offscreen_gl_platform(prefer)
    if platform is not None:
        os.environ["MUJOCO_GL"] = platform
        os.environ.setdefault("PYOPENGL_PLATFORM", platform)
    return platform
