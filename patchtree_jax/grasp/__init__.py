"""Contact frames, wrench sets, force closure and Ferrari–Canny quality (JAX kernels, paper Section V-A)."""

from patchtree_jax.grasp.hull import Capacities, HullResult
from patchtree_jax.grasp.quality import (
    QualityInfo,
    capacity_tiers,
    force_closure,
    grasp_quality,
    quality_kernel,
)
from patchtree_jax.grasp.refine import RefinedBracket, refine_bracket
from patchtree_jax.grasp.wrench import (
    contact_wrench_disks,
    disk_boundary_points,
    grasp_matrix,
    tangent_frame,
    unit_normals,
)

__all__ = [
    "Capacities",
    "HullResult",
    "QualityInfo",
    "RefinedBracket",
    "capacity_tiers",
    "contact_wrench_disks",
    "disk_boundary_points",
    "force_closure",
    "grasp_matrix",
    "grasp_quality",
    "quality_kernel",
    "refine_bracket",
    "tangent_frame",
    "unit_normals",
]
