"""check_grasps end to end on a 7 cm sphere, verified independently in a fresh MuJoCo model."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest
import trimesh

from patchtree_jax.hand import DISTAL_BODIES, check_grasps, load_shadow_hand_spec
from patchtree_jax.hand.model import distal_collision_geom

RADIUS = 0.035


def _sphere_grasp(angles_deg: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    a = np.radians(np.asarray(angles_deg, dtype=float))
    n = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)
    return RADIUS * n, n


@pytest.fixture(scope="module")
def solved():
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=RADIUS)
    # thumb opposing two fingers 36 degrees apart (~22 mm, the finger spacing) on a great circle;
    # then targets 30 cm apart (no hand reaches them)
    p0, n0 = _sphere_grasp((0.0, 162.0, 198.0))
    far = np.array([[0.0, 0.0, 0.15], [0.0, 0.0, -0.15], [0.02, 0.0, -0.15]])
    far_n = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [0.0, 0.0, -1.0]])
    points, normals = np.stack([p0, far]), np.stack([n0, far_n])
    return sphere, points, normals, check_grasps(sphere, points, normals, seed=0)


def test_sphere_grasp_feasible_and_far_infeasible(solved):
    _, _, _, sols = solved
    good, far = sols
    assert good.feasible
    assert "rh_thdistal" in good.fingers
    assert np.all(good.fingertip_error_mm <= 2.0) and np.all(good.normal_error_deg <= 20.0)
    assert good.penetration_mm <= 2.0
    assert not far.feasible
    assert far.fingertip_error_mm.max() > 2.0


def test_independent_check_in_fresh_model(solved):
    """Reported qpos into a freshly loaded model, the object at the reported pose, mj_forward:
    each contact point within 2 mm of its finger's distal collision geom (mj_geomDistance), and no
    hand collision geom more than 2 mm inside the (convex) sphere."""
    sphere, points, _, sols = solved
    sol = sols[0]
    rot = sol.object_rotation
    world = points[0] @ rot.T + sol.object_pos
    spec = load_shadow_hand_spec()
    spec.add_mesh(name="object_mesh", uservert=sphere.vertices.ravel(), userface=sphere.faces.ravel())
    obj = spec.worldbody.add_body(name="object", pos=sol.object_pos, quat=sol.object_quat_wxyz)
    obj.add_geom(name="object_geom", type=mujoco.mjtGeom.mjGEOM_MESH, meshname="object_mesh")
    for i, p in enumerate(world):
        spec.worldbody.add_geom(
            name=f"contact_{i}",
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[1e-4, 0, 0],
            pos=p,
            contype=0,
            conaffinity=0,
        )
    model = spec.compile()
    data = mujoco.MjData(model)
    for name, value in sol.qpos.items():
        data.qpos[model.joint(name).qposadr[0]] = value
    mujoco.mj_forward(model, data)
    for i, body in enumerate(sol.fingers):
        assert body in DISTAL_BODIES
        dist = mujoco.mj_geomDistance(
            model, data, model.geom(f"contact_{i}").id, distal_collision_geom(model, body), 0.05, None
        )
        assert dist + 1e-4 <= 2e-3, (body, dist)
    # the object mesh in the fresh model sits where the contacts say
    obj_geom = model.geom("object_geom").id
    for i in range(len(world)):
        gap = mujoco.mj_geomDistance(model, data, model.geom(f"contact_{i}").id, obj_geom, 0.05, None)
        assert abs(gap) < 1e-3
    hand_geoms = [
        g for g in range(model.ngeom) if model.geom_group[g] == 3 and model.geom_bodyid[g] != obj.id
    ]
    worst = min(mujoco.mj_geomDistance(model, data, g, obj_geom, 0.05, None) for g in hand_geoms)
    assert worst >= -2e-3 - 3e-4  # convex hull of the sphere mesh: MuJoCo's exact signed distance


def test_to_json_fields(solved):
    sol = solved[3][0]
    out = sol.to_json()
    assert set(out) == {
        "feasible",
        "fingers",
        "qpos",
        "object_pose",
        "fingertip_error_mm",
        "normal_error_deg",
        "penetration_mm",
        "assignments_tried",
    }
    assert set(out["object_pose"]) == {"pos", "quat"}
    assert len(out["object_pose"]["quat"]) == 4
    assert abs(np.linalg.norm(out["object_pose"]["quat"]) - 1.0) < 1e-9
    assert len(out["fingers"]) == len(out["fingertip_error_mm"]) == 3
    # the thumb and two fingers skipping at most one (ff-mf, ff-rf, mf-rf, mf-lf, rf-lf: 5 pairs), the
    # thumb on each of the 3 contacts, the pair in both orders: 5 * 3 * 2
    assert out["assignments_tried"] == 30
    assert len(out["qpos"]) == 24 and all(isinstance(v, float) for v in out["qpos"].values())
    json.dumps(out)


def test_pad_reach_bound_holds_for_sampled_postures_in_mujoco_c():
    """The triangle-inequality bound on pad-to-pad distances against MuJoCo C's forward kinematics at
    random joint angles within the limits (wrist at zero)."""
    from patchtree_jax.hand.check import pad_reach_bound_m, within_reach
    from patchtree_jax.hand.model import WRIST_JOINTS, hand_info, load_shadow_hand

    model, info = load_shadow_hand(), hand_info()
    data = mujoco.MjData(model)
    rng = np.random.default_rng(3)
    low, high = info.joint_range.T
    wrist = np.array([model.joint(j).name in WRIST_JOINTS for j in range(model.njnt)])
    bound = pad_reach_bound_m()
    widest = np.zeros_like(bound)
    for _ in range(400):
        data.qpos[:] = np.where(wrist, 0.0, rng.uniform(low, high))
        mujoco.mj_kinematics(model, data)
        pads = data.site_xpos[info.pad_site]
        widest = np.maximum(widest, np.linalg.norm(pads[:, None] - pads[None], axis=-1))
    assert np.all(widest <= bound + 1e-9)
    assert widest.max() > 0.5 * bound.max()  # a bound, but not a vacuous one
    # Contacts farther apart than any pads can be are refused without IK; a hand-sized grasp is not.
    span = bound.max() + 0.01
    far = np.array([[[0.0, 0.0, 0.0], [span, 0.0, 0.0], [0.0, 0.02, 0.0]]])
    near = np.array([[[0.0, 0.0, 0.0], [0.06, 0.0, 0.0], [0.0, 0.05, 0.0]]])
    assert within_reach(np.concatenate([far, near])).tolist() == [False, True]
