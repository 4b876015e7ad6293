"""Stand-ins for ``patchtree_jax.batch.process_object`` in the batch tests.

They live in their own light module (standard library only) because the batch workers, local
processes and Ray workers alike, import them by name: a Ray worker that has to import the test
module, and with it JAX, would spend seconds of the time limit on that.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any


def hang_if_slow(path: str, key: str, options: Any) -> dict[str, Any]:
    """Objects named *slow* write their worker's process id next to the mesh and hang."""
    if "slow" in key:
        Path(path).with_suffix(".pid").write_text(str(os.getpid()))
        time.sleep(600)
    return {"object": key, "path": path, "status": "ok", "pid": os.getpid()}
