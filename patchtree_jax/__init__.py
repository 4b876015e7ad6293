"""patchtree-jax: patch-tree grasp planning (Jia, Xue, Tang) as a JAX-vectorised batch grasp evaluator.

Public API (imported lazily so that ``import patchtree_jax`` stays fast):
``load_mesh``, ``ObjectMesh``, ``build_tree``, ``PatchTree``, ``grasp_quality``,
``plan``, ``PlanResult``, ``enable_cache`` and the exception types in ``patchtree_jax.errors``.
"""

from __future__ import annotations

import importlib
from typing import Any

from patchtree_jax.errors import HandError, MeshError, ParameterError, PatchTreeError, SimulationError

__version__ = "0.1.0"

_LAZY = {
    "ObjectMesh": "patchtree_jax.mesh",
    "load_mesh": "patchtree_jax.mesh",
    "build_tree": "patchtree_jax.tree",
    "PatchTree": "patchtree_jax.tree",
    "grasp_quality": "patchtree_jax.grasp",
    "plan": "patchtree_jax.search",
    "PlanResult": "patchtree_jax.search",
    "enable_cache": "patchtree_jax._jax_config",
}

__all__ = [
    "HandError",
    "MeshError",
    "ParameterError",
    "PatchTreeError",
    "SimulationError",
    *_LAZY,
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'patchtree_jax' has no attribute {name!r}")
