"""Stand-ins for ``patchtree_jax.batch.process_object`` in the batch tests.

They live in their own light module (standard library only) because the batch workers, local
processes and Ray workers alike, import them by name: a Ray worker that has to import the test
module, and with it JAX, would spend seconds of the time limit on that.

Run as a script, ``python tests/batch_stand_ins.py ARGS`` is ``patchtree batch ARGS`` with
``hang_if_slow`` standing in for the planner (for tests that signal the command).
"""

from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path
from typing import Any


def hang_if_slow(path: str, key: str, options: Any) -> dict[str, Any]:
    """Objects named *slow* write their worker's process id next to the mesh and hang; objects named
    *bad* raise, as a planner's internal failure would."""
    if "bad" in key:
        raise RuntimeError(f"{key} is bad")
    if "slow" in key:
        Path(path).with_suffix(".pid").write_text(str(os.getpid()))
        time.sleep(600)
    return {"object": key, "path": path, "status": "ok", "pid": os.getpid()}


def report_caches(path: str, key: str, options: Any) -> dict[str, Any]:
    """The worker's compilation-cache folder and stored-programs folder, as its record."""
    from patchtree_jax import _programs

    jax = sys.modules.get("jax")
    cache = jax.config.jax_compilation_cache_dir if jax is not None else None
    programs = _programs.folder()
    return {"object": key, "path": path, "status": "ok", "jax_cache": cache,
            "programs": None if programs is None else str(programs)}  # fmt: skip


if __name__ == "__main__":  # not in the spawned workers, which import this file as __mp_main__
    signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal, even if started ignoring it
    from batch_stand_ins import hang_if_slow as stand_in  # by module name, for the workers to import

    import patchtree_jax.batch
    from patchtree_jax.cli import main

    patchtree_jax.batch.process_object = stand_in
    sys.exit(main(["batch", *sys.argv[1:]]))
