"""``mujoco.mjx``, imported without its notices about an absent optional backend.

At import, mujoco-mjx prints "Failed to import warp: ..." and "Failed to import mujoco_warp: ..." on
stdout when NVIDIA Warp (its optional GPU backend) is not installed. This project does not use Warp, so
those two lines are dropped; anything else printed at import goes to stderr, so stdout stays the result.
"""

from __future__ import annotations

import contextlib
import io
import sys
from types import ModuleType

#: Lines printed by ``mujoco.mjx`` at import where Warp is absent (not an error for this project).
OPTIONAL_BACKEND_NOTICES: tuple[str, ...] = ("Failed to import warp:", "Failed to import mujoco_warp:")


def import_mjx() -> ModuleType:
    """The ``mujoco.mjx`` module (raises ImportError as the import does)."""
    captured = io.StringIO()
    with contextlib.redirect_stdout(captured):
        from mujoco import mjx
    for line in captured.getvalue().splitlines():
        if line.strip() and not line.startswith(OPTIONAL_BACKEND_NOTICES):
            print(line, file=sys.stderr)
    return mjx
