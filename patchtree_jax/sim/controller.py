"""Grasp execution controller: joint impedance set so that the contact forces first balance gravity.

Section VI of the paper: "the normal finger contact forces are initialised to counter the gravity of
the object only. As the adversary force in one direction increases, impedance control adjusts the
finger forces accordingly."

1. Balancing forces. A linear program over linearised friction cones (pyramids of 8 edges inscribed
   in the cone of friction ``mu``, refined to 16, 32 and 64 edges when 8 cannot balance: the scene's
   cones are elliptic, and a grasp in force closure under exact cones is balanced by a fine enough
   inscribed pyramid) finds contact forces ``f_i`` applied by the fingertips that balance
   the object's weight, force and torque about its centre of mass, with the least total normal
   force: the paper's "gravity only" (``squeeze = 1``). With ``squeeze = s > 1`` an internal force
   (zero net wrench, inside the cones; it exists for force-closure grasps) is added so that the
   total normal force is ``s`` times that least one: equilibrium unchanged, more friction margin.
   Passive joint impedance cannot hold at ``s = 1`` (the weight sits on the cone boundaries, and
   any settling motion slips). A grip force ``F`` (N) instead sets the total normal force itself, the
   same for every grasp compared, as the paper's hardware tests did ("the sums of normal contact
   forces were kept at 3 N for all tested grasps"): ``s = F / least``. A grasp whose least balancing
   force exceeds ``F`` gets its balancing forces scaled down to ``F`` (``s < 1``): it cannot hold the
   object at that grip, and the simulation shows it. The protocols default to ``F = 2 m g / mu``.
2. Joint torques. ``tau = sum_i J_i(p_i)^T f_i + g(q)``: each fingertip's translational Jacobian at
   its contact point, plus the hand's own gravity (``qfrc_bias`` at rest), so the posture is an
   equilibrium of hand and object.
3. Impedance. Each joint is driven by the model's position servo ``tau = kp (q_ref - q) - d qdot``
   (stiffness ``kp`` of the actuator, damping ``d`` of the joint), with ``q_ref = q + tau / kp``:
   the fingers are commanded past contact by exactly the deflection that produces the balancing
   forces. Under a disturbance the object pushes the fingers off ``q``; the servo's stiffness turns
   that deflection into larger (or smaller) contact forces: the forces adjust as the disturbance
   grows, without any change of the commanded set-points. A joint on a limit needs its set-point
   past the limit (``scene.build_scene(servo_overtravel=True)``, the default), else its torque is
   lost. The same ``ctrl`` vector drives both backends, so MuJoCo C and MJX run the same controller.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.optimize import linprog

from patchtree_jax.errors import SimulationError
from patchtree_jax.sim.scene import SimScene


@dataclass(frozen=True)
class GraspCommand:
    """The commanded set-points of one grasp and what they were computed from.

    Attributes:
        ctrl: ``[nu]`` position set-points (rad).
        qpos: ``[nq]`` initial configuration (hand at the IK solution, object at its pose).
        contact_forces: ``[m, 3]`` N, balancing forces applied to the object by the fingertips (world).
        normal_forces: ``[m]`` N, their components along the inward normals.
        torques: ``[nu]`` N·m, actuator torques at the set-point deflection.
        saturated: whether some required torque exceeded its actuator's force range, or its
            set-point fell outside the actuator's ``ctrlrange`` (the torque is then not exerted; with
            the scene's ``servo_overtravel`` off this happens at joint limits).
        squeeze: total normal force over the least that balances the weight (below 1: a grip force
            too small to balance it).
        least_normal_force: N, the least total normal force that balances the weight.
        fingers: the distal body of each contact.
        ctrl_free_fall: ``[nu]`` set-points for a hand whose mount falls freely (gravity cancelled:
            the six-direction test): the same total normal force as internal (zero-wrench) forces only,
            with no weight to carry and no gravity of the hand to compensate; ``None`` if not computed.
        free_fall_forces: ``[m, 3]`` N, the contact forces of those set-points (world).
    """

    ctrl: np.ndarray
    qpos: np.ndarray
    contact_forces: np.ndarray
    normal_forces: np.ndarray
    torques: np.ndarray
    saturated: bool
    squeeze: float
    least_normal_force: float = 0.0
    fingers: tuple[str, ...] = ()
    ctrl_free_fall: np.ndarray | None = None
    free_fall_forces: np.ndarray | None = None


_PYRAMID_EDGES = (8, 16, 32, 64)  # edges of the inscribed friction pyramids tried, coarse first


def _coarsest_feasible(solve):
    """``solve(n_edges)`` for the first pyramid of ``_PYRAMID_EDGES`` where it is not None (else None)."""
    return next((out for out in map(solve, _PYRAMID_EDGES) if out is not None), None)


def tangent_frame(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit tangents ``s, t [..., 3]`` of unit normals ``[..., 3]`` (DESIGN.md convention)."""
    normal = np.asarray(normal, dtype=np.float64)
    ref = np.where(np.abs(normal[..., :1]) >= 0.9, np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0]))
    s = np.cross(normal, ref)
    s /= np.linalg.norm(s, axis=-1, keepdims=True)
    return s, np.cross(normal, s)


def balancing_contact_forces(
    points: np.ndarray,
    inward_normals: np.ndarray,
    centre: np.ndarray,
    external_force: np.ndarray,
    *,
    mu: float,
    n_edges: int = 8,
) -> np.ndarray | None:
    """Least-total-normal-force contact forces ``[m, 3]`` (N) that balance an external force at ``centre``.

    Solves ``min sum_i f_i . n_i`` subject to ``sum_i f_i = -external_force``,
    ``sum_i (p_i - c) x f_i = 0`` and ``f_i`` in the ``n_edges``-edge pyramid inscribed in the cone of
    friction ``mu`` around the inward normal ``n_i``. Returns None when infeasible.

    Args:
        points: ``[m, 3]`` m, contact points; inward_normals: ``[m, 3]`` unit, into the object.
        centre: ``[3]`` m, the point the external force acts at (centre of mass).
        external_force: ``[3]`` N, e.g. the weight ``m g``.
    """
    points = np.asarray(points, dtype=np.float64)
    normals = np.asarray(inward_normals, dtype=np.float64)
    s, t = tangent_frame(normals)
    angles = 2.0 * np.pi * np.arange(n_edges) / n_edges
    edges = (
        normals[:, None, :]
        + mu * np.cos(angles)[None, :, None] * s[:, None, :]
        + mu * np.sin(angles)[None, :, None] * t[:, None, :]
    )  # [m, k, 3], normal component 1
    arm = points - np.asarray(centre, dtype=np.float64)
    torques = np.cross(arm[:, None, :], edges)  # [m, k, 3]
    a_eq = np.concatenate([edges.reshape(-1, 3).T, torques.reshape(-1, 3).T], axis=0)  # [6, m k]
    b_eq = np.concatenate([-np.asarray(external_force, dtype=np.float64), np.zeros(3)])
    result = linprog(np.ones(a_eq.shape[1]), A_eq=a_eq, b_eq=b_eq, bounds=(0, None), method="highs")
    if result.status != 0:
        return None
    weights = result.x.reshape(len(points), n_edges)
    return np.einsum("mk,mkd->md", weights, edges)


def internal_squeeze_forces(
    points: np.ndarray, inward_normals: np.ndarray, centre: np.ndarray, *, mu: float, n_edges: int = 8
) -> np.ndarray | None:
    """An internal force ``[m, 3]`` (zero net wrench) with every normal component >= 1, least total.

    Exists (strictly inside the cones) exactly when the grasp is in force closure; None otherwise.
    Adding a multiple of it to balancing forces squeezes harder without disturbing equilibrium.
    """
    points = np.asarray(points, dtype=np.float64)
    normals = np.asarray(inward_normals, dtype=np.float64)
    m = len(points)
    s, t = tangent_frame(normals)
    angles = 2.0 * np.pi * np.arange(n_edges) / n_edges
    edges = (
        normals[:, None, :]
        + mu * np.cos(angles)[None, :, None] * s[:, None, :]
        + mu * np.sin(angles)[None, :, None] * t[:, None, :]
    )
    arm = points - np.asarray(centre, dtype=np.float64)
    torques = np.cross(arm[:, None, :], edges)
    a_eq = np.concatenate([edges.reshape(-1, 3).T, torques.reshape(-1, 3).T], axis=0)
    # normal component of f_i is the sum of its edge weights (each edge has unit normal part)
    a_ub = -np.kron(np.eye(m), np.ones((1, n_edges)))
    result = linprog(
        np.ones(m * n_edges),
        A_ub=a_ub,
        b_ub=-np.ones(m),
        A_eq=a_eq,
        b_eq=np.zeros(6),
        bounds=(0, None),
        method="highs",
    )
    if result.status != 0:
        return None
    return np.einsum("mk,mkd->md", result.x.reshape(m, n_edges), edges)


def grasp_command(
    scene: SimScene,
    hand_qpos: np.ndarray,
    object_pos: np.ndarray,
    object_quat_wxyz: np.ndarray,
    contact_points: np.ndarray,
    contact_normals: np.ndarray,
    finger_bodies: list[str] | tuple[str, ...],
    *,
    squeeze: float = 2.0,
    grip_force: float | None = None,
    gravity: np.ndarray | None = None,
) -> GraspCommand:
    """Set-points that hold the object at its pose with balancing contact forces (see module docstring).

    Args:
        scene: the compiled scene.
        hand_qpos: ``[nh]`` rad, hand joints in ``scene.hand_joint_names`` order.
        object_pos: ``[3]`` m, object_quat_wxyz: ``[4]``: object pose in the world.
        contact_points: ``[m, 3]`` m, object-frame contact points; contact_normals: ``[m, 3]``
            outward unit normals (object frame).
        finger_bodies: ``m`` distal body names, the finger touching each contact.
        squeeze: ≥ 1, total normal force as a multiple of the least that balances the weight
            (1: the paper's "gravity only"); the excess is an internal (zero-wrench) force.
        grip_force: N, the total normal force instead (``squeeze`` is then ignored): see the module
            docstring; below the least balancing force the forces are scaled down to it.
        gravity: ``[3]`` m/s², the model's by default.
    """
    if squeeze < 1.0:
        raise SimulationError(f"squeeze must be >= 1, got {squeeze}")
    if grip_force is not None and not (np.isfinite(grip_force) and grip_force > 0):
        raise SimulationError(f"grip_force must be a positive number of newtons, got {grip_force}")
    model = scene.model
    points = np.asarray(contact_points, dtype=np.float64)
    normals = np.asarray(contact_normals, dtype=np.float64)
    if points.ndim != 2 or points.shape != normals.shape or points.shape[1] != 3:
        raise SimulationError("contact points and normals must both be [m, 3]")
    if len(finger_bodies) != len(points):
        raise SimulationError(f"{len(points)} contacts but {len(finger_bodies)} finger bodies")
    qpos = scene.initial_qpos(hand_qpos, object_pos, object_quat_wxyz)
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_forward(model, data)
    rot = data.xmat[scene.object_body].reshape(3, 3)
    centre = data.xipos[scene.object_body].copy()
    world_points = np.asarray(object_pos) + points @ rot.T
    inward = -(normals @ rot.T)
    inward /= np.linalg.norm(inward, axis=1, keepdims=True)
    g = np.asarray(model.opt.gravity if gravity is None else gravity, dtype=np.float64)
    weight = scene.object_mass * g

    # The scene's cones are elliptic (exact); the LPs use inscribed pyramids, refined until feasible, so
    # that a grasp in force closure under the exact cones (as planned) is not refused by a coarse pyramid.
    forces = _coarsest_feasible(
        lambda k: balancing_contact_forces(world_points, inward, centre, weight, mu=scene.mu, n_edges=k)
    )
    if forces is None:
        raise SimulationError(
            "the contacts cannot balance the object's weight within the friction cones "
            f"(inscribed pyramids of up to {_PYRAMID_EDGES[-1]} edges)"
        )
    least = float(np.einsum("md,md->", forces, inward))
    if grip_force is not None:
        squeeze = float(grip_force) / least
        if squeeze < 1.0:  # the grip cannot balance the weight: the forces it can give, in proportion
            forces = forces * squeeze
    internal = _coarsest_feasible(
        lambda k: internal_squeeze_forces(world_points, inward, centre, mu=scene.mu, n_edges=k)
    )
    internal_normal = 0.0 if internal is None else float(np.einsum("md,md->", internal, inward))
    if squeeze > 1.0 and internal is not None:
        total = np.einsum("md,md->", forces, inward)
        forces = forces + (squeeze - 1.0) * total / internal_normal * internal
    total_normal = float(np.einsum("md,md->", forces, inward))

    bias = np.asarray(data.qfrc_bias, dtype=np.float64).copy()  # gravity of hand and object at rest
    torque, ctrl, saturated = _set_points(scene, data, qpos, world_points, forces, finger_bodies, bias)
    # Free fall (the six-direction test): nothing weighs anything, so the same total normal force is
    # all internal squeeze (none if the contacts cannot squeeze without a net wrench), at rest qfrc_bias
    # (Coriolis terms vanish, gravity cancelled) is zero.
    free = np.zeros_like(forces) if internal is None else total_normal / internal_normal * internal
    ctrl_free = _set_points(scene, data, qpos, world_points, free, finger_bodies, np.zeros_like(bias))[1]
    return GraspCommand(
        ctrl=ctrl,
        qpos=qpos,
        contact_forces=forces,
        normal_forces=np.einsum("md,md->m", forces, inward),
        torques=torque,
        saturated=saturated,
        squeeze=float(squeeze),
        least_normal_force=least,
        fingers=tuple(finger_bodies),
        ctrl_free_fall=ctrl_free,
        free_fall_forces=free,
    )


def _set_points(scene: SimScene, data, qpos, world_points, forces, finger_bodies, bias):
    """``(torques [nu] N·m, ctrl [nu] rad, saturated)``: position set-points whose deflection makes the
    actuators exert ``bias [nv]`` (N·m; the object's entries are ignored) plus the joint torques that
    apply ``forces [m, 3]`` (N, world) at ``world_points [m, 3]`` through the fingers' bodies, at the
    configuration of ``data`` (``qpos [nq]``)."""
    model = scene.model
    tau = bias.copy()
    tau[scene.object_dof_adr : scene.object_dof_adr + 6] = 0.0
    jacp = np.zeros((3, model.nv))
    for point, force, name in zip(world_points, forces, finger_bodies, strict=True):
        body = model.body(name).id
        mujoco.mj_jac(model, data, jacp, None, point, body)
        tau += jacp.T @ force
    torque = tau[scene.actuator_dof_adr]
    kp = scene.actuator_kp
    q = qpos[scene.actuator_qpos_adr]
    lo, hi = scene.actuator_force_range[:, 0], scene.actuator_force_range[:, 1]
    saturated = bool(np.any((torque < lo - 1e-9) | (torque > hi + 1e-9)))
    ctrl = q + np.clip(torque, lo, hi) / kp
    ctrl_range = np.asarray(model.actuator_ctrlrange, dtype=np.float64)
    clipped = (ctrl < ctrl_range[:, 0] - 1e-9) | (ctrl > ctrl_range[:, 1] + 1e-9)
    saturated = saturated or bool(np.any(clipped & (np.abs(torque) > 1e-6)))
    return torque, np.clip(ctrl, ctrl_range[:, 0], ctrl_range[:, 1]), saturated
