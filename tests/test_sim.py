"""Simulation: scene, balancing forces, disturbances and the Section VI protocols (MuJoCo C backend)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from patchtree_jax.errors import SimulationError
from patchtree_jax.sim.collision_shape import is_convex_solid, object_collision_pieces
from patchtree_jax.sim.controller import balancing_contact_forces, grasp_command, internal_squeeze_forces
from patchtree_jax.sim.demo_grasp import closed_hand_sphere_grasp, sphere_arrays, sphere_scene
from patchtree_jax.sim.disturbance import Disturbance, applied_wrenches, mount_acceleration
from patchtree_jax.sim.protocols import ProtocolConfig, analyse, build_batch, run_protocols, sphere_directions
from patchtree_jax.sim.rollout import rollout

RADIUS, MASS = 0.03, 0.1


@pytest.fixture(scope="module")
def scene():
    return sphere_scene(RADIUS, MASS)


@pytest.fixture(scope="module")
def grasp(scene):
    return closed_hand_sphere_grasp(scene)


def command(scene, grasp, squeeze=2.0):
    hand = grasp.hand
    q = np.array([hand.qpos[n] for n in scene.hand_joint_names])
    return grasp_command(
        scene,
        q,
        hand.object_pos,
        hand.object_quat_wxyz,
        grasp.points,
        grasp.normals,
        hand.fingers,
        squeeze=squeeze,
    )


def test_scene_object_mass_inertia_and_hull(scene):
    model = scene.model
    body = scene.object_body
    assert model.body_mass[body] == pytest.approx(MASS)
    # solid sphere: I = 2/5 m r^2 about every axis (closed form)
    assert np.allclose(model.body_inertia[body], 0.4 * MASS * RADIUS**2, rtol=1e-9)
    geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == body]
    assert len(geoms) == 1 and model.geom_type[geoms[0]] == mujoco.mjtGeom.mjGEOM_MESH
    mesh = model.geom_dataid[geoms[0]]
    assert model.mesh_graph[model.mesh_graphadr[mesh]] <= 64  # hull vertices within MJX's limit
    assert model.geom_condim[geoms[0]] == 3 and model.geom_friction[geoms[0], 0] == pytest.approx(0.5)
    assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC


def test_non_convex_object_is_decomposed(tmp_path, monkeypatch):
    import trimesh

    monkeypatch.setenv("PATCHTREE_CACHE", str(tmp_path))
    # an L-shaped solid: two boxes; far from its hull (volume ratio 3/4)
    a = trimesh.creation.box(extents=[0.06, 0.02, 0.02])
    b = trimesh.creation.box(extents=[0.02, 0.02, 0.04])
    b.apply_translation([-0.02, 0.0, 0.03])
    solid = trimesh.boolean.union([a, b], engine="manifold")
    assert not is_convex_solid(solid.vertices, solid.faces)
    pieces = object_collision_pieces(solid.vertices, solid.faces, max_pieces=4)
    assert 2 <= len(pieces) <= 4
    # the pieces' hulls cover the solid (points well inside either box lie in some piece) and are not
    # its hull: together about the L's 4.0e-5 m^3, not the hull's 5.6e-5
    from scipy.spatial import ConvexHull, Delaunay

    rng = np.random.default_rng(0)
    in_a = rng.uniform([-0.027, -0.009, -0.009], [0.027, 0.009, 0.009], (500, 3))
    in_b = rng.uniform([-0.029, -0.009, 0.012], [-0.011, 0.009, 0.048], (500, 3))
    inside = np.concatenate([in_a, in_b])
    covered = np.zeros(len(inside), dtype=bool)
    for piece in pieces:
        covered |= Delaunay(piece).find_simplex(inside) >= 0
    assert covered.all(), f"{(~covered).sum()} of {len(inside)} inner points outside every piece"
    volume = sum(ConvexHull(piece).volume for piece in pieces)
    assert 0.95 * 4.0e-5 < volume < 1.15 * 4.0e-5, volume
    assert list(tmp_path.rglob("*.npz")), "decomposition is cached on disk"
    import coacd

    def no_coacd(*args, **kwargs):
        raise AssertionError("CoACD ran again: the cache was not used")

    monkeypatch.setattr(coacd, "run_coacd", no_coacd)
    again = object_collision_pieces(solid.vertices, solid.faces, max_pieces=4)
    assert all(np.array_equal(p, q) for p, q in zip(pieces, again, strict=True))
    v, f = sphere_arrays(0.02)
    assert len(object_collision_pieces(v, f)) == 1


def test_balancing_forces_two_finger_closed_form():
    """Antipodal horizontal pinch of weight W: each finger carries W/2 tangentially, W/(2 mu) normally."""
    mu, weight = 0.5, np.array([0.0, 0.0, -0.981])
    points = np.array([[0.03, 0.0, 0.0], [-0.03, 0.0, 0.0]])
    inward = np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    forces = balancing_contact_forces(points, inward, np.zeros(3), weight, mu=mu, n_edges=4)
    assert forces is not None
    assert np.allclose(forces.sum(axis=0), -weight, atol=1e-9)
    assert np.allclose(np.cross(points, forces).sum(axis=0), 0.0, atol=1e-9)
    assert np.allclose(forces[:, 2], 0.4905, atol=1e-9)
    assert np.allclose(np.einsum("md,md->m", forces, inward), 0.4905 / mu, atol=1e-9)
    # one finger cannot balance a force it cannot push
    assert balancing_contact_forces(points[:1], inward[:1], np.zeros(3), weight, mu=mu) is None
    internal = internal_squeeze_forces(points, inward, np.zeros(3), mu=mu)
    assert np.allclose(internal.sum(axis=0), 0.0, atol=1e-9)
    assert np.all(np.einsum("md,md->m", internal, inward) >= 1 - 1e-9)


def test_inscribed_pyramid_refines_to_the_exact_cone():
    """Two contacts whose connecting line is 25.7 deg off each normal, toward a pyramid face's middle:
    inside the exact cone (atan 0.5 = 26.6 deg) but outside the inscribed 8-edge pyramid (there the
    friction reaches only 0.5 cos(pi/8), 24.8 deg), so only a finer pyramid finds the internal force."""
    from patchtree_jax.sim.controller import tangent_frame

    mu, theta = 0.5, np.radians(25.7)
    points = np.array([[-0.03, 0.0, 0.0], [0.03, 0.0, 0.0]])
    line = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])  # from each contact towards the other
    inward = []
    for axis in line:
        s, t = tangent_frame(axis)
        mid_face = np.cos(np.pi / 8) * s + np.sin(np.pi / 8) * t  # halfway between edges 0 and 1
        inward.append(np.cos(theta) * axis - np.sin(theta) * mid_face)
    inward = np.array(inward)
    assert np.allclose(np.degrees(np.arccos(np.einsum("md,md->m", inward, line))), 25.7)
    assert internal_squeeze_forces(points, inward, np.zeros(3), mu=mu, n_edges=8) is None
    internal = internal_squeeze_forces(points, inward, np.zeros(3), mu=mu, n_edges=64)
    assert internal is not None
    assert np.allclose(internal.sum(axis=0), 0.0, atol=1e-9)
    tangential = internal - np.einsum("md,md->m", internal, inward)[:, None] * inward
    ratio = np.linalg.norm(tangential, axis=1) / np.einsum("md,md->m", internal, inward)
    assert np.all(ratio <= mu + 1e-9)  # inside the exact cone


def test_applied_wrenches_total_is_inertial_plus_external():
    masses = np.array([0.0, 1.0, 0.5, 0.2])
    params = Disturbance.none(2, t_start=0.1).as_dict()
    params.update(
        force_dir=np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]),
        force_rate=np.array([2.0, 0.0]),
        accel_axis=np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),
        accel_rate=np.array([0.0, 4.0]),
        accel_max=np.array([0.0, 1.0]),
        accel_freq=np.array([0.0, 2.0]),
    )
    t = np.array([0.6, 0.225])
    w = applied_wrenches(params, t, masses, object_body=3)
    # rollout 0: ramp 2 N/s for 0.5 s = 1 N on body 3 only, no inertial force
    assert np.allclose(w[0, :, :3].sum(axis=0), [0.0, 0.0, 1.0])
    assert np.allclose(w[0, 3, :3], [0.0, 0.0, 1.0])
    # rollout 1: amplitude min(4 * 0.125, 1) = 0.5, sin(2 pi 2 0.125) = 1 -> a = 0.5 z
    a = mount_acceleration(params, t)[1]
    assert np.allclose(a, [0.0, 0.0, 0.5])
    assert np.allclose(w[1, :, :3], -masses[:, None] * a[None])
    assert np.allclose(w[..., 3:], 0.0)


def test_weight_ramp_carries_the_weight_at_first_then_fades(scene, grasp):
    """The load ramp of the settle: +m g on the object at t = 0, half at weight_ramp / 2, none after. The
    six-direction rollouts fall freely from the start instead: every body's weight is cancelled (an
    inertial force -m_b g on each) at every time, and there is no load ramp."""
    config = ProtocolConfig.quick()
    assert 0 < config.weight_ramp <= config.settle_time
    qpos, ctrl, dist, layout = build_batch(scene, [command(scene, grasp)], config)
    params = dist.as_dict()
    gravity = np.asarray(scene.model.opt.gravity)
    weight = scene.object_mass * gravity
    free = layout.kind == 2
    assert free.sum() == 6
    for t, share in ((0.0, 1.0), (0.5 * config.weight_ramp, 0.5), (config.weight_ramp, 0.0)):
        w = applied_wrenches(params, np.full(dist.batch, t), scene.body_mass, scene.object_body)
        assert np.allclose(w[~free, scene.object_body, :3], -share * weight[None], atol=1e-9)
        assert np.allclose(w[free][:, :, :3], -scene.body_mass[None, :, None] * gravity, atol=1e-9)
    none = Disturbance.none(2, 0.1).as_dict()
    assert np.allclose(applied_wrenches(none, np.zeros(2), scene.body_mass, scene.object_body), 0.0)
    with pytest.raises(SimulationError):
        build_batch(scene, [command(scene, grasp)], ProtocolConfig(settle_time=0.1, weight_ramp=0.2))


def test_directions():
    """26: the cube's 6 face, 12 edge and 8 corner directions; 6: the axes; otherwise spread evenly
    (a Fibonacci sphere: mean near 0, no two directions close, none far from every other)."""
    d = sphere_directions(26)
    cube = {(x, y, z) for x in (-1, 0, 1) for y in (-1, 0, 1) for z in (-1, 0, 1)} - {(0, 0, 0)}
    expected = np.array(sorted(tuple(np.array(c) / np.linalg.norm(c)) for c in cube))
    assert d.shape == (26, 3)
    np.testing.assert_allclose(np.array(sorted(map(tuple, d))), expected, atol=1e-12)
    six = sphere_directions(6)
    np.testing.assert_allclose(np.abs(six).sum(axis=1), 1.0)
    np.testing.assert_allclose(six.sum(axis=0), 0.0, atol=1e-12)
    f = sphere_directions(40)
    assert f.shape == (40, 3) and np.allclose(np.linalg.norm(f, axis=1), 1.0)
    assert np.linalg.norm(f.mean(axis=0)) < 0.05
    angle = np.degrees(np.arccos(np.clip(f @ f.T, -1, 1))) + np.diag(np.full(40, 360.0))
    # 40 equal caps packed hexagonally: neighbours sqrt(8 pi / (sqrt(3) 40)) = 0.60 rad = 34.5 deg apart
    assert 20 < angle.min(axis=1).min() and angle.min(axis=1).max() < 50


def test_grasp_holds_and_open_hand_drops(scene, grasp):
    """Held with the balancing set-points; opening the fingers (all set-points zero) drops it."""
    cmd = command(scene, grasp)
    assert not cmd.saturated
    qpos = np.stack([cmd.qpos, cmd.qpos])
    ctrl = np.stack([cmd.ctrl, np.zeros_like(cmd.ctrl)])
    config = ProtocolConfig(settle_time=0.0)
    trace = rollout(scene, qpos, ctrl, Disturbance.none(2), duration=0.6, backend="mujoco")
    layout = build_batch(scene, [cmd], ProtocolConfig.quick())[3]
    layout = type(layout)(np.zeros(2, int), np.array([1, 1]), np.array([[0, 0, 1.0]] * 2), ["z", "z"])
    out = analyse(scene, trace, Disturbance.none(2), layout, config)
    assert out["displacement"][0].max() < 2e-3
    assert not out["dropped"][0]
    assert out["dropped"][1] and out["slip_record"][1] < len(trace.time)
    # commanded balancing forces are what the fingertips press with after the motion settles
    touch = trace.sensordata[0, -1, scene.sensor_touch][:3]
    assert np.allclose(touch, cmd.normal_forces, rtol=0.35, atol=0.3)


def test_grip_force_sets_the_total_normal_force_and_too_little_drops(scene, grasp):
    """A grip force of twice the least balancing total gives the squeeze-2 forces; half of it cannot
    balance the weight: the forces are scaled down (squeeze 0.5) and MuJoCo drops the object, where the
    full grip holds it."""
    least = command(scene, grasp, squeeze=1.0).normal_forces.sum()
    by_squeeze = command(scene, grasp, squeeze=2.0)
    hand = grasp.hand
    q = np.array([hand.qpos[n] for n in scene.hand_joint_names])
    args = (scene, q, hand.object_pos, hand.object_quat_wxyz, grasp.points, grasp.normals, hand.fingers)
    full = grasp_command(*args, grip_force=2.0 * least)
    np.testing.assert_allclose(full.contact_forces, by_squeeze.contact_forces, rtol=1e-9, atol=1e-12)
    assert full.squeeze == pytest.approx(2.0) and full.least_normal_force == pytest.approx(least)
    weak = grasp_command(*args, grip_force=0.5 * least)
    assert weak.squeeze == pytest.approx(0.5)
    assert weak.normal_forces.sum() == pytest.approx(0.5 * least)
    qpos = np.stack([full.qpos, weak.qpos])
    ctrl = np.stack([full.ctrl, weak.ctrl])
    trace = rollout(scene, qpos, ctrl, Disturbance.none(2), duration=0.6, backend="mujoco")
    layout = build_batch(scene, [full], ProtocolConfig.quick())[3]
    layout = type(layout)(np.zeros(2, int), np.array([1, 1]), np.array([[0, 0, 1.0]] * 2), ["z", "z"])
    out = analyse(scene, trace, Disturbance.none(2), layout, ProtocolConfig(settle_time=0.0))
    assert not out["dropped"][0] and out["displacement"][0].max() < 2e-3
    assert out["dropped"][1]
    with pytest.raises(SimulationError, match="grip_force"):
        grasp_command(*args, grip_force=-1.0)


def test_protocols_quick_and_stronger_squeeze_never_holds_less(scene, grasp):
    cmds = [command(scene, grasp, squeeze=s) for s in (1.5, 2.5)]
    results, trace, layout, _ = run_protocols(scene, cmds, ProtocolConfig.quick(), backend="mujoco")
    assert len(results) == 2
    for res in results:
        assert [a["axis"] for a in res["axes"]] == ["y", "z"]
        # the closed-hand sphere grasp settles near its planned pose
        assert 0.0 <= res["settle_displacement_mm"] < 5.0
        assert res["executed_as_planned"]
        assert res["unloaded_fingers"] == [] and res["slip_distance_mm"] == 5.0
        assert len(res["max_resisted_force"]) == 6
        for axis in res["axes"]:
            lo, hi = axis["max_held_accel"]
            assert lo <= 0.0 <= hi
    weak = np.array([f["force"] for f in results[0]["max_resisted_force"]])
    strong = np.array([f["force"] for f in results[1]["max_resisted_force"]])
    resolution = ProtocolConfig.quick().force_rate * ProtocolConfig.quick().record_every * scene.timestep
    assert weak.max() > 0
    # total held force over directions never decreases with a stronger squeeze
    assert strong.sum() >= weak.sum() - resolution * len(weak)


def test_bad_inputs(scene):
    with pytest.raises(SimulationError):
        rollout(scene, np.zeros((2, 3)), np.zeros((2, scene.model.nu)), Disturbance.none(2), duration=0.01)
    with pytest.raises(SimulationError):
        rollout(
            scene,
            np.zeros((1, scene.model.nq)),
            np.zeros((1, scene.model.nu)),
            Disturbance.none(1),
            duration=0.01,
            backend="warp",
        )
    v, f = sphere_arrays(0.02)
    with pytest.raises(SimulationError):
        from patchtree_jax.sim.scene import build_scene

        build_scene(v, f, -1.0, np.eye(3))


def _held_by_commanded_forces(scene, cmd, points_world, fingers, seconds=0.3):
    """Largest joint drift (rad) of the hand, object removed, under the commanded contact forces."""
    model = scene.model
    data = mujoco.MjData(model)
    data.qpos[:] = cmd.qpos
    data.qpos[scene.object_qpos_adr : scene.object_qpos_adr + 3] = [0.0, 0.0, 5.0]
    data.ctrl[:] = cmd.ctrl
    for _ in range(int(seconds / model.opt.timestep)):
        mujoco.mj_step1(model, data)
        data.qfrc_applied[:] = 0.0
        for point, force, body in zip(points_world, cmd.contact_forces, fingers, strict=True):
            mujoco.mj_applyFT(model, data, -force, np.zeros(3), point, model.body(body).id, data.qfrc_applied)
        mujoco.mj_step2(model, data)
    return float(np.abs(data.qpos[scene.hand_qpos_adr] - cmd.qpos[scene.hand_qpos_adr]).max())


def test_servo_overtravel_keeps_a_joint_on_its_limit_in_equilibrium(scene, grasp):
    """A joint the IK leaves on a limit, its balancing torque pointing beyond it: the set-point must
    lie past the limit (widened ctrlrange) or the finger leaves the planned posture."""
    shipped = sphere_scene(RADIUS, MASS, servo_overtravel=False)
    model = scene.model
    joints = model.actuator_trnid[:, 0]
    assert np.allclose(shipped.model.actuator_ctrlrange[:, 0], shipped.model.jnt_range[joints, 0])
    assert np.all(model.actuator_ctrlrange[:, 0] < model.jnt_range[joints, 0])
    assert np.all(model.actuator_ctrlrange[:, 1] > model.jnt_range[joints, 1])
    hand = grasp.hand
    q = np.array([hand.qpos[n] for n in scene.hand_joint_names])
    cmd = command(scene, grasp)
    # put the most loaded finger joint of the grasp on the limit its torque pushes toward
    a = int(np.argmax(np.abs(cmd.torques) * (np.arange(model.nu) >= 2)))
    j = list(scene.hand_qpos_adr).index(scene.actuator_qpos_adr[a])
    q[j] = model.jnt_range[joints[a], 1 if cmd.torques[a] > 0 else 0]
    out = {}
    for name, sc in (("widened", scene), ("shipped", shipped)):
        c = grasp_command(
            sc, q, hand.object_pos, hand.object_quat_wxyz, grasp.points, grasp.normals, hand.fingers
        )
        assert np.sign(c.torques[a]) == np.sign(cmd.torques[a]) and abs(c.torques[a]) > 1e-3
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, np.asarray(hand.object_quat_wxyz, dtype=np.float64))
        world = np.asarray(hand.object_pos) + grasp.points @ rot.reshape(3, 3).T
        out[name] = _held_by_commanded_forces(sc, c, world, hand.fingers)
    assert out["widened"] < 5e-3
    assert out["shipped"] > 10 * out["widened"]


def test_results_cover_the_protocols_window_only(scene, grasp):
    """The rollout runs in whole chunks of records and may run past the protocol's duration (1.5 s instead
    of the quick 1.3 s), with the force ramp and the shake going on: the results are those of the
    protocol's window. A grasp that holds a gentle ramp to the end has held exactly ``force_max`` (the
    ramp's value at settle + ramp_time, analytically), never more, and a shake no more than ``shake_max``.
    Before, the overshoot made the held force 0.04 N for a 0.02 N ramp, and a shake row's 'dropped' was
    decided at the overshoot's end (the can of ../shared/meshes: 20.9 mm at 1.3 s, 19.7 mm at 1.5 s)."""
    config = ProtocolConfig(
        settle_time=0.2,
        weight_ramp=0.1,
        n_directions=6,
        force_max=0.02,
        ramp_time=0.4,
        shake_max=0.05,
        six_hold=0.1,
    )  # 0.6 s: 60 records, run as two chunks of 50 (1.0 s)
    results, trace, _, _ = run_protocols(scene, [command(scene, grasp)], config, backend="mujoco")
    record = config.record_every * scene.timestep
    assert trace.time[-1] <= config.duration + 1e-9
    for held in results[0]["max_resisted_force"]:
        assert held["held_to_end"]
        assert config.force_max - config.force_rate * 2 * record <= held["force"] <= config.force_max + 1e-9
    for axis in results[0]["axes"]:
        assert not axis["dropped"] and not axis["slipped"]
        assert max(abs(a) for a in axis["max_held_accel"]) <= config.shake_max + 1e-9


def test_six_direction_test_falls_freely_without_carrying_the_weight(scene, grasp):
    """The six-direction test cancels gravity (the mount falls freely). Nothing then weighs anything: the
    fingers squeeze with the grip's total normal force as internal forces alone (zero net force and
    torque on the object, checked here in NumPy), and with no test force the held object stays where it
    settled. Before, the fingers kept the set-points that carry the weight and pushed the object up by
    it (a 19.8 m/s² test along +z, 0.2 m/s² along -z)."""
    cmd = command(scene, grasp)
    data = mujoco.MjData(scene.model)
    data.qpos[:] = cmd.qpos
    mujoco.mj_forward(scene.model, data)
    rot = data.xmat[scene.object_body].reshape(3, 3)
    world_points = np.asarray(grasp.hand.object_pos) + np.asarray(grasp.points) @ rot.T
    arm = world_points - data.xipos[scene.object_body]
    free = cmd.free_fall_forces
    scale = MASS * 9.81
    np.testing.assert_allclose(free.sum(axis=0), 0.0, atol=1e-6 * scale)  # no net force
    np.testing.assert_allclose(np.cross(arm, free).sum(axis=0), 0.0, atol=1e-6 * scale * RADIUS)  # or torque
    inward = -(np.asarray(grasp.normals) @ rot.T)
    assert np.einsum("md,md->", free, inward) == pytest.approx(cmd.normal_forces.sum(), rel=1e-9)
    config = ProtocolConfig(settle_time=0.3, weight_ramp=0.15, n_directions=6, ramp_time=0.1,
                            six_accel=0.0, six_hold=0.5, shake_max=0.05)  # fmt: skip
    qpos, ctrl, dist, layout = build_batch(scene, [cmd], config)
    six = layout.kind == 2
    trace = rollout(scene, qpos[six], ctrl[six], dist.take(np.flatnonzero(six)), duration=config.duration,
                    record_every=config.record_every, backend="mujoco")  # fmt: skip
    pos = trace.sensordata[:, :, scene.sensor_object_pos]
    ref = int(np.searchsorted(trace.time, config.settle_time - 1e-9))
    drift = np.linalg.norm(pos[:, ref:] - pos[:, ref : ref + 1], axis=-1).max(axis=1)
    assert np.all(drift < 1e-3), drift  # metres; before: several mm, the object pushed up


def test_ordinary_grasp_puts_no_contact_on_a_crease(monkeypatch):
    """The ordinary grasp of Fig. 6 samples off the creases, as the planner's contacts are: on a cube,
    whose edges and corners are crease vertices (their normals lie between faces 90 deg apart), every
    force-closure candidate handed to the hand lies on a face; without the exclusion, some do not."""
    from types import SimpleNamespace

    import patchtree_jax.hand as hand_module
    from patchtree_jax.mesh import load_mesh
    from patchtree_jax.sim.ordinary import ordinary_grasp

    mesh = load_mesh("cube")
    crease = np.asarray(mesh.crease_vertex, dtype=bool)
    assert 0 < crease.sum() < mesh.n_vertices
    handed: list[np.ndarray] = []

    def check_grasps(mesh, points, normals, seed=0):  # the hand accepts nothing: every candidate is seen
        handed.append(np.asarray(points))
        return [SimpleNamespace(feasible=False) for _ in points]

    monkeypatch.setattr(hand_module, "check_grasps", check_grasps)
    on_crease = {}
    for exclude in (True, False):
        handed.clear()
        with pytest.raises(SimulationError, match="feasible for the Shadow Hand"):
            ordinary_grasp(mesh, seed=1, n_samples=512, max_checked=64, exclude_creases=exclude)
        points = np.concatenate(handed).reshape(-1, 3)
        # a vertex's index from its position: the cube's vertices are distinct points
        index = np.argmin(np.linalg.norm(mesh.vertices[None] - points[:, None], axis=-1), axis=1)
        on_crease[exclude] = int(crease[index].sum())
    assert on_crease[True] == 0
    assert on_crease[False] > 0
