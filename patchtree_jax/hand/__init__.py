"""Shadow Hand kinematic feasibility: model with pad sites, JAX forward kinematics, batched IK.

Public face: ``load_shadow_hand_spec``, ``load_shadow_hand``, ``check_grasps``, ``HandSolution``,
``solve_ik_cpu`` (the MuJoCo reference solver) and ``finger_assignments``.
"""

from __future__ import annotations

from patchtree_jax.hand.assignment import finger_assignments
from patchtree_jax.hand.check import (
    NORMAL_TOL_DEG,
    PENETRATION_TOL_M,
    POSITION_TOL_M,
    HandSolution,
    check_grasps,
)
from patchtree_jax.hand.model import (
    DISTAL_BODIES,
    FINGERS,
    PAD_SITES,
    hand_info,
    load_shadow_hand,
    load_shadow_hand_spec,
    shadow_hand_xml_path,
)

__all__ = [
    "DISTAL_BODIES",
    "FINGERS",
    "NORMAL_TOL_DEG",
    "PAD_SITES",
    "PENETRATION_TOL_M",
    "POSITION_TOL_M",
    "HandSolution",
    "check_grasps",
    "finger_assignments",
    "hand_info",
    "load_shadow_hand",
    "load_shadow_hand_spec",
    "shadow_hand_xml_path",
]
