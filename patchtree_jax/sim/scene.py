"""The hand–object scene: the shipped Shadow Hand with the object as a free body, for MuJoCo and MJX.

World frame and gravity
-----------------------
The world is the frame of ``right_hand.xml`` as shipped (the frame of ``HandSolution.object_pos``):
``rh_forearm`` is fixed at the origin, the fingers point along world +x and, with the wrist at
zero, the palm faces world +z. Gravity is MuJoCo's default, ``(0, 0, -9.81)`` m/s²: the object is
held above an upward-facing palm and the fingers carry its weight. The shake axes of the paper
(Fig. 6: "y rightward, z upward") are the world y and z axes, so the z shake is along gravity.

The moving mount
----------------
The forearm stays welded to the world and the mount's translational acceleration ``a(t)`` is applied
as the exact equivalent in the mount's (non-inertial, non-rotating) frame: every body ``b`` receives
the inertial force ``-m_b a(t)`` at its centre of mass (``xfrc_applied``). For a pure translation
this *is* the dynamics of a shaken hand seen from the hand, with no tracking error of a mount
controller and identically in MuJoCo C and MJX. Positions and slips are therefore measured relative
to the palm as the paper's test does.

Object
------
A free body with the mesh's mass and full inertia tensor about its centre of mass (the object frame
of ``ObjectMesh`` is the centre-of-mass frame), collision geoms = the convex pieces of
``collision_shape.object_collision_pieces`` (hull ≤ 64 vertices each, built by MuJoCo with
``maxhullvert``), ``condim=3`` (point contact with Coulomb friction, the paper's contact model),
sliding friction μ = the planner's. Hand–object contacts are explicit contact pairs (every hand
collision geom beyond the wrist × every object piece) carrying μ, ``solref`` and ``solimp``; the
hand's own self-contacts are off by default (``hand_self_collision``). Explicit pairs keep MJX's
per-step collision work (and compile time) to the pairs that matter, as in MJX's own Shadow Hand
scene. With ``fingertip_shape="capsule"`` (or ``"sphere"``) the five distal meshes are replaced in
these pairs by a primitive fitted to them (``sim.fingertip_shape``: least squares on the hull
surface, surface through the IK's pad point), which MJX collides far more cheaply than mesh–mesh.

Actuators
---------
The hand's position servos as shipped (gain ``kp``, ``forcerange``), except that each ``ctrlrange``
(shipped equal to its joint's range, or [0, 180°] for J1/J2) is widened to
``max |forcerange| / kp`` beyond both joint limits (``servo_overtravel``, on by default). The grasp
controller commands every joint past its IK angle by ``torque / kp``, and the IK often puts joints
on a limit (thumb THJ5 at +60°, little finger LFJ5 at 45°, J3 at -15°...) with the balancing torque
pointing beyond it. With the shipped ranges that set-point was clipped to the limit, the servo
exerted no torque there, and the finger left the planned posture at once (potato: the object sagged
11 mm onto the little finger's proximal link). A set-point past the limit is a servo pushing
against its stop: the joint limit still bounds the motion and takes any excess torque.

Solver
------
Options MJX supports: elliptic friction cones (exact Coulomb cones, like the planner's
``cone="exact"``), the Newton solver, ``impratio=10`` (as shipped; stiff friction against slip),
Euler integration with ``eulerdamp`` off as shipped, and a 2 ms step (half the contact time
constant, 5 ms, of the hand's plastic). MJX restrictions checked: mesh–mesh (SAT), mesh–capsule,
mesh–box and mesh–sphere pairs exist; no margin on meshes; condim 3.

Sensors (the same in both backends, read per step)
--------------------------------------------------
``object_pos`` (3): object origin in the palm frame; ``object_quat`` (4): object orientation in the
palm frame; ``touch_<finger>`` (5): normal contact force (N) summed over contacts of each distal
body (a 3 cm sphere site around its pad).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from patchtree_jax.errors import SimulationError
from patchtree_jax.sim.collision_shape import MJX_MAX_HULL_VERTICES, object_collision_pieces
from patchtree_jax.sim.fingertip_shape import FINGERTIP_SHAPES, capsule_fit

#: Distal bodies in the order of the touch sensors.
FINGER_DISTALS: tuple[str, ...] = ("rh_thdistal", "rh_ffdistal", "rh_mfdistal", "rh_rfdistal", "rh_lfdistal")
PALM_BODY = "rh_palm"
OBJECT_BODY = "object"
TOUCH_RADIUS = 0.03


def hand_spec() -> mujoco.MjSpec:
    """A fresh spec of the right Shadow Hand (the hand module's, with pad sites, when available)."""
    try:
        from patchtree_jax.hand.model import load_shadow_hand_spec

        return load_shadow_hand_spec()
    except ImportError:  # pragma: no cover - the hand module is part of the package
        import os

        from patchtree_jax._mjx import import_mjx

        package = os.path.dirname(import_mjx().__file__)
        path = os.path.join(package, "test_data", "shadow_hand", "right_hand.xml")
        return mujoco.MjSpec.from_file(path)


@dataclass(frozen=True, eq=False)
class SimScene:
    """A compiled hand–object scene and the indices the controllers and protocols need.

    Attributes:
        model: the compiled ``MjModel`` (do not modify in place).
        mu: sliding friction coefficient of the hand–object contacts.
        object_mass: kg.
        object_body: body id of the object.
        object_qpos_adr: first of the 7 qpos entries (pos, quat wxyz) of the object's free joint.
        object_dof_adr: first of its 6 dofs.
        hand_joint_names: ``[nh]`` hinge joints of the hand, model order.
        hand_qpos_adr: ``[nh]`` their qpos addresses; hand_dof_adr: ``[nh]`` their dof addresses.
        actuator_qpos_adr: ``[nu]`` qpos address of each actuator's joint.
        actuator_dof_adr: ``[nu]`` dof address of each actuator's joint.
        actuator_kp: ``[nu]`` position gains (N·m/rad); actuator_force_range: ``[nu, 2]`` N·m.
        palm_body: body id; distal_bodies: ``[5]`` body ids in ``FINGER_DISTALS`` order.
        sensor_object_pos, sensor_object_quat, sensor_touch: slices of ``sensordata``.
        n_pieces: number of convex collision pieces of the object.
        fingertip_shape: ``"mesh"``, ``"capsule"`` or ``"sphere"`` (see ``build_scene``).
    """

    model: mujoco.MjModel
    mu: float
    object_mass: float
    object_body: int
    object_qpos_adr: int
    object_dof_adr: int
    hand_joint_names: tuple[str, ...]
    hand_qpos_adr: np.ndarray
    hand_dof_adr: np.ndarray
    actuator_qpos_adr: np.ndarray
    actuator_dof_adr: np.ndarray
    actuator_kp: np.ndarray
    actuator_force_range: np.ndarray
    palm_body: int
    distal_bodies: np.ndarray
    sensor_object_pos: slice
    sensor_object_quat: slice
    sensor_touch: slice
    n_pieces: int
    fingertip_shape: str = "mesh"

    @property
    def body_mass(self) -> np.ndarray:
        """``[nbody]`` kg."""
        return np.asarray(self.model.body_mass, dtype=np.float64)

    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    def initial_qpos(
        self, hand_qpos: np.ndarray, object_pos: np.ndarray, object_quat_wxyz: np.ndarray
    ) -> np.ndarray:
        """Full ``qpos [..., nq]`` from hand joint angles ``[..., nh]`` (rad) and the object pose (world)."""
        hand_qpos = np.asarray(hand_qpos, dtype=np.float64)
        batch = np.broadcast_shapes(
            hand_qpos.shape[:-1], np.shape(object_pos)[:-1], np.shape(object_quat_wxyz)[:-1]
        )
        qpos = np.broadcast_to(np.asarray(self.model.qpos0, dtype=np.float64), (*batch, self.model.nq)).copy()
        qpos[..., self.hand_qpos_adr] = hand_qpos
        a = self.object_qpos_adr
        qpos[..., a : a + 3] = object_pos
        quat = np.asarray(object_quat_wxyz, dtype=np.float64)
        qpos[..., a + 3 : a + 7] = quat / np.linalg.norm(quat, axis=-1, keepdims=True)
        return qpos


def _sensor_slice(model: mujoco.MjModel, name: str, count: int = 1) -> slice:
    first = model.sensor(name if count == 1 else f"{name}_0")
    start = int(model.sensor_adr[first.id])
    if count == 1:
        return slice(start, start + int(model.sensor_dim[first.id]))
    return slice(start, start + count)


def _add_fingertip_primitive(spec: mujoco.MjSpec, distal: str, shape: str) -> str:
    """Add the fitted capsule or sphere to a distal body (contacts only through explicit pairs)."""
    fit = capsule_fit(distal)
    name = f"{distal}_tip_{shape}"
    geom = spec.body(distal).add_geom(
        name=name,
        contype=0,
        conaffinity=0,
        condim=3,
        group=3,
        rgba=[0.3, 0.5, 0.9, 0.5],
    )
    if shape == "capsule":
        geom.type = mujoco.mjtGeom.mjGEOM_CAPSULE
        geom.size = [fit.radius, fit.half_length, 0.0]
        geom.pos = fit.centre.tolist()
        geom.quat = fit.quat.tolist()
    else:
        geom.type = mujoco.mjtGeom.mjGEOM_SPHERE
        geom.size = [fit.radius, 0.0, 0.0]
        geom.pos = fit.sphere_centre.tolist()
    return name


def widen_ctrl_ranges(model: mujoco.MjModel) -> None:
    """Widen every joint actuator's ``ctrlrange`` (in place) to at least its joint's range plus
    ``max |forcerange| / kp`` on both sides: the set-point a position servo needs to exert its
    largest torque at either limit."""
    joints = np.asarray(model.actuator_trnid[:, 0])
    limits = np.asarray(model.jnt_range[joints], dtype=np.float64)
    kp = np.asarray(model.actuator_gainprm[:, 0], dtype=np.float64)
    reach = np.abs(np.asarray(model.actuator_forcerange, dtype=np.float64)).max(axis=1) / kp
    shipped = np.asarray(model.actuator_ctrlrange, dtype=np.float64).copy()
    model.actuator_ctrlrange[:, 0] = np.minimum(shipped[:, 0], limits[:, 0] - reach)
    model.actuator_ctrlrange[:, 1] = np.maximum(shipped[:, 1], limits[:, 1] + reach)


def build_scene(
    vertices: np.ndarray,
    faces: np.ndarray,
    mass: float,
    inertia: np.ndarray,
    *,
    mu: float = 0.5,
    timestep: float = 0.002,
    solver_iterations: int = 8,
    ls_iterations: int = 8,
    max_hull_vertices: int = MJX_MAX_HULL_VERTICES,
    max_pieces: int = 12,
    max_contact_points: int = 24,
    max_geom_pairs: int = 6,
    hand_self_collision: bool = False,
    contact_bodies: tuple[str, ...] | None = None,
    fingertip_hull_vertices: int | None = None,
    fingertip_shape: str = "mesh",
    servo_overtravel: bool = True,
    pieces: list[np.ndarray] | None = None,
    use_cache: bool = True,
) -> SimScene:
    """Compile the Shadow Hand with the object as a free body.

    Args:
        vertices: ``[n, 3]`` m, object surface in its centre-of-mass frame (``ObjectMesh.vertices``).
        faces: ``[f, 3]``.
        mass: kg; inertia: ``[3, 3]`` kg·m² about the centre of mass.
        mu: sliding friction (the planner's).
        timestep: s.
        solver_iterations, ls_iterations: Newton solver iterations and line-search iterations.
        max_hull_vertices: MuJoCo ``maxhullvert`` of every piece (≤ 64 for MJX).
        max_pieces: CoACD piece budget for non-convex objects.
        max_contact_points: MJX ``max_contact_points`` (contacts kept per step, deepest first).
        max_geom_pairs: MJX ``max_geom_pairs`` (pairs of one collision function evaluated per step,
            nearest first by a bounding-sphere broad phase).
        hand_self_collision: keep the hand's own finger–finger / finger–palm contacts (off by
            default: the tests only concern hand–object contacts, and every pair costs MJX time).
        contact_bodies: hand bodies whose collision geoms touch the object (default: all beyond
            the wrist: palm, phalanges, thumb); e.g. ``FINGER_DISTALS`` for fingertips only.
        fingertip_hull_vertices: ``maxhullvert`` of the distal collision meshes (hulls of 66 and 78
            vertices as shipped); fewer vertices make MJX's separating-axis test cheaper (speed knob).
        fingertip_shape: collision shape of the five distal bodies against the object: ``"mesh"``
            (the shipped distal mesh, default), ``"capsule"`` or ``"sphere"`` (a primitive fitted to
            that mesh with its surface through the IK's pad point, ``sim.fingertip_shape``; MJX
            collides it with the object hull by ``capsule_convex`` / ``sphere_convex`` instead of the
            mesh–mesh separating-axis test). The primitive replaces the distal mesh in the
            hand–object pairs only; hand self-collision, when on, keeps the meshes.
        pieces: convex point sets to use instead of computing them.
        use_cache: use the on-disk decomposition cache.
    """
    if not (mass > 0 and np.isfinite(mass)):
        raise SimulationError(f"object mass must be positive, got {mass}")
    if not mu > 0:
        raise SimulationError(f"friction coefficient must be positive, got {mu}")
    if not 4 <= max_hull_vertices <= MJX_MAX_HULL_VERTICES:
        raise SimulationError(
            f"max_hull_vertices must be in [4, {MJX_MAX_HULL_VERTICES}], got {max_hull_vertices}"
        )
    inertia = np.asarray(inertia, dtype=np.float64)
    if inertia.shape != (3, 3) or np.any(np.linalg.eigvalsh(0.5 * (inertia + inertia.T)) <= 0):
        raise SimulationError("object inertia must be a positive definite [3, 3] matrix")
    if fingertip_shape not in FINGERTIP_SHAPES:
        raise SimulationError(f"fingertip_shape must be one of {FINGERTIP_SHAPES}, got {fingertip_shape!r}")
    if pieces is None:
        pieces = object_collision_pieces(vertices, faces, max_pieces=max_pieces, use_cache=use_cache)

    spec = hand_spec()
    opt = spec.option
    opt.timestep = timestep
    opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    opt.solver = mujoco.mjtSolver.mjSOL_NEWTON
    opt.iterations = solver_iterations
    opt.ls_iterations = ls_iterations
    opt.impratio = 10.0
    opt.gravity = [0.0, 0.0, -9.81]
    for numeric in spec.numerics:
        if numeric.name == "max_contact_points":
            numeric.data = [float(max_contact_points)]
        if numeric.name == "max_geom_pairs":
            numeric.data = [float(max_geom_pairs)]
    if fingertip_hull_vertices is not None:
        for mesh in spec.meshes:
            if mesh.name in ("f_distal_pst_214", "th_distal_pst_190"):
                mesh.maxhullvert = int(fingertip_hull_vertices)
    hand_geoms = []
    for i, geom in enumerate(spec.geoms):
        if not (geom.contype or geom.conaffinity):
            continue
        body_name = geom.parent.name
        wanted = body_name not in ("rh_forearm", "rh_wrist")
        if contact_bodies is not None:
            wanted = body_name in contact_bodies
        if fingertip_shape != "mesh" and body_name in FINGER_DISTALS:
            wanted = False  # replaced by the fitted primitive below
        if wanted:
            if not geom.name:
                geom.name = f"hand_collision_{i}"
            hand_geoms.append(geom.name)
        if not hand_self_collision:
            geom.contype = 0
            geom.conaffinity = 0
    if fingertip_shape != "mesh":
        for distal in FINGER_DISTALS:
            if contact_bodies is not None and distal not in contact_bodies:
                continue
            hand_geoms.append(_add_fingertip_primitive(spec, distal, fingertip_shape))

    body = spec.worldbody.add_body(name=OBJECT_BODY, pos=[0.33, 0.0, 0.1])
    body.add_freejoint(name="object_free")
    body.explicitinertial = True
    body.mass = float(mass)
    body.ipos = [0.0, 0.0, 0.0]
    body.fullinertia = [
        inertia[0, 0],
        inertia[1, 1],
        inertia[2, 2],
        inertia[0, 1],
        inertia[0, 2],
        inertia[1, 2],
    ]
    for i, points in enumerate(pieces):
        mesh = spec.add_mesh(name=f"object_piece_{i}")
        mesh.uservert = np.asarray(points, dtype=np.float64).reshape(-1).tolist()
        mesh.maxhullvert = int(max_hull_vertices)
        mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_CONVEX
        body.add_geom(
            name=f"object_geom_{i}",
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=f"object_piece_{i}",
            contype=0,
            conaffinity=0,
            condim=3,
            priority=1,
            friction=[float(mu), 0.005, 0.0001],
            solref=[0.005, 1.0],
            solimp=[0.9, 0.99, 0.0005, 0.5, 2.0],
            rgba=[0.85, 0.6, 0.3, 1.0],
            group=0,
        )
        for hand_geom in hand_geoms:
            spec.add_pair(
                geomname1=hand_geom,
                geomname2=f"object_geom_{i}",
                condim=3,
                friction=[float(mu), float(mu), 0.005, 0.0001, 0.0001],
                solref=[0.005, 1.0],
                solimp=[0.9, 0.99, 0.0005, 0.5, 2.0],
            )
    for distal in FINGER_DISTALS:
        site = spec.body(distal).add_site(
            name=f"{distal}_touch", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[TOUCH_RADIUS, 0, 0], group=5
        )
        site.pos = [0.0, 0.0, 0.015]
    spec.add_sensor(
        name="object_pos",
        type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
        objtype=mujoco.mjtObj.mjOBJ_BODY,
        objname=OBJECT_BODY,
        reftype=mujoco.mjtObj.mjOBJ_BODY,
        refname=PALM_BODY,
    )
    spec.add_sensor(
        name="object_quat",
        type=mujoco.mjtSensor.mjSENS_FRAMEQUAT,
        objtype=mujoco.mjtObj.mjOBJ_BODY,
        objname=OBJECT_BODY,
        reftype=mujoco.mjtObj.mjOBJ_BODY,
        refname=PALM_BODY,
    )
    for i, distal in enumerate(FINGER_DISTALS):
        spec.add_sensor(
            name=f"touch_{i}",
            type=mujoco.mjtSensor.mjSENS_TOUCH,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            objname=f"{distal}_touch",
        )
    try:
        model = spec.compile()
    except Exception as exc:
        raise SimulationError(f"cannot compile the hand-object scene: {exc}") from exc

    if servo_overtravel:
        widen_ctrl_ranges(model)
    hinge = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    free = model.joint("object_free").id
    trn = np.asarray(model.actuator_trnid[:, 0])
    if np.any(model.actuator_trntype != mujoco.mjtTrn.mjTRN_JOINT):
        raise SimulationError("every actuator of the hand is expected to drive one joint")
    return SimScene(
        model=model,
        mu=float(mu),
        object_mass=float(model.body_mass[model.body(OBJECT_BODY).id]),
        object_body=int(model.body(OBJECT_BODY).id),
        object_qpos_adr=int(model.jnt_qposadr[free]),
        object_dof_adr=int(model.jnt_dofadr[free]),
        hand_joint_names=tuple(model.joint(j).name for j in hinge),
        hand_qpos_adr=np.asarray(model.jnt_qposadr[hinge]),
        hand_dof_adr=np.asarray(model.jnt_dofadr[hinge]),
        actuator_qpos_adr=np.asarray(model.jnt_qposadr[trn]),
        actuator_dof_adr=np.asarray(model.jnt_dofadr[trn]),
        actuator_kp=np.asarray(model.actuator_gainprm[:, 0], dtype=np.float64).copy(),
        actuator_force_range=np.asarray(model.actuator_forcerange, dtype=np.float64).copy(),
        palm_body=int(model.body(PALM_BODY).id),
        distal_bodies=np.array([model.body(b).id for b in FINGER_DISTALS]),
        sensor_object_pos=_sensor_slice(model, "object_pos"),
        sensor_object_quat=_sensor_slice(model, "object_quat"),
        sensor_touch=_sensor_slice(model, "touch", count=len(FINGER_DISTALS)),
        n_pieces=len(pieces),
        fingertip_shape=fingertip_shape,
    )


def build_scene_for_mesh(mesh, **kwargs) -> SimScene:
    """``build_scene`` from an ``ObjectMesh`` (vertices in its centre-of-mass frame, mass, inertia)."""
    return build_scene(mesh.vertices, mesh.faces, float(mesh.mass), np.asarray(mesh.inertia), **kwargs)
