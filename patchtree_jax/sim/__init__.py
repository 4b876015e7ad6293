"""Simulated grasp execution and the Section VI tests (resisted-force polytope, shake, six directions).

Public face:

- ``build_scene`` / ``build_scene_for_mesh`` -> ``SimScene``: the shipped Shadow Hand with the object
  as a free body (convex hull or CoACD pieces), explicit hand–object contact pairs, sensors.
- ``grasp_command`` -> ``GraspCommand``: set-points whose joint impedance balances the weight.
- ``rollout`` -> ``Trace``: batched rollouts, ``backend="mujoco"`` (``mujoco.rollout``, threads) or
  ``"mjx"`` (vmap + scan, sharded over ``devices``); ``"auto"`` picks MJX on a GPU.
- ``ProtocolConfig``, ``run_protocols``: all tests of all grasps of one object in one batch.
- ``simulate_grasps``, ``plan_and_simulate``: from grasps (or a mesh) to the ``patchtree shake`` JSON.
- ``ordinary_grasp``: a random feasible force-closure grasp (the paper's "ordinary" grasp).
"""

from __future__ import annotations

from patchtree_jax.sim.controller import GraspCommand, balancing_contact_forces, grasp_command
from patchtree_jax.sim.disturbance import Disturbance
from patchtree_jax.sim.ordinary import OrdinaryGrasp, ordinary_grasp
from patchtree_jax.sim.protocols import ProtocolConfig, run_protocols
from patchtree_jax.sim.rollout import Trace, resolve_backend, rollout
from patchtree_jax.sim.scene import SimScene, build_scene, build_scene_for_mesh
from patchtree_jax.sim.simulate import GraspToTest, SimulationRun, plan_and_simulate, simulate_grasps

__all__ = [
    "Disturbance",
    "GraspCommand",
    "GraspToTest",
    "OrdinaryGrasp",
    "ProtocolConfig",
    "SimScene",
    "SimulationRun",
    "Trace",
    "balancing_contact_forces",
    "build_scene",
    "build_scene_for_mesh",
    "grasp_command",
    "ordinary_grasp",
    "plan_and_simulate",
    "resolve_backend",
    "rollout",
    "run_protocols",
    "simulate_grasps",
]
