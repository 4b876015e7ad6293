"""Planning options that light modules check or default without importing the planner or the mesh stack.

``patchtree_jax.batch`` (whose parent process stays free of JAX, see ``batch._jax_cache_settings``) and
the command line validate and record these before any work; the planner and ``load_mesh`` use the same
names and values.
"""

from __future__ import annotations

import math
from numbers import Integral

from patchtree_jax.errors import ParameterError

FEATURE_SCALE_M = 1e-3
"""Default radius (m) over which ``load_mesh`` averages normals and curvature on meshes finer than it
(:mod:`patchtree_jax.mesh.smoothing`)."""

HANDS = ("none", "shadow")


def check_plan_params(fingers: int, mu: float, hand: str, cone: str | int) -> None:
    """Raise ``ParameterError`` unless ``fingers`` is 3 to 5, ``mu`` positive and finite, ``hand`` one of
    ``HANDS`` and ``cone`` ``"exact"`` or an edge count of at least 3."""
    if not isinstance(fingers, Integral) or not 3 <= int(fingers) <= 5:
        raise ParameterError(
            f"fingers must be 3, 4 or 5 (got {fingers!r}): point contacts need at least 3 for force closure, "
            "and the Shadow Hand has 5 fingers"
        )
    if not (isinstance(mu, int | float) and math.isfinite(mu) and mu > 0):
        raise ParameterError(f"mu must be a positive finite friction coefficient (got {mu!r})")
    if hand not in HANDS:
        raise ParameterError(f"hand must be one of {HANDS} (got {hand!r})")
    if not (cone == "exact" or (isinstance(cone, Integral) and int(cone) >= 3)):
        raise ParameterError(f"cone must be 'exact' or an edge count >= 3 (got {cone!r})")


def check_devices(devices: int | None, kernel: str) -> None:
    """Raise ``ParameterError`` unless ``devices`` is None or a positive integer, and is None or 1 for a
    kernel other than "jax" (only the XLA kernels shard their batches over JAX devices).  Whether that
    many devices exist is checked where JAX is loaded (``plan``, ``grasp_quality``)."""
    if devices is None:
        return
    if isinstance(devices, bool) or not isinstance(devices, Integral) or devices < 1:
        raise ParameterError(f"devices must be a positive number of JAX devices (got {devices!r})")
    if kernel != "jax" and devices != 1:
        raise ParameterError(
            f"devices={devices} splits the XLA kernels' batches only: use kernel 'jax', not {kernel!r}"
        )
