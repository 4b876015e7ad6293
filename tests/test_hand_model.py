"""The Shadow Hand model with pad sites, and the JAX forward kinematics against MuJoCo C."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from patchtree_jax.hand.ik_jax import solver_arrays
from patchtree_jax.hand.kinematics import forward_kinematics, pad_frames_and_jacobians
from patchtree_jax.hand.model import (
    DISTAL_BODIES,
    PAD_SITES,
    distal_collision_geom,
    geom_mesh_vertices_in_body,
    hand_info,
    load_shadow_hand,
    load_shadow_hand_spec,
)


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return load_shadow_hand()


def test_pad_sites_on_distal_bodies(model):
    for body, site in zip(DISTAL_BODIES, PAD_SITES, strict=True):
        assert model.site_bodyid[model.site(site).id] == model.body(body).id
    # the shipped model has no J1/J2 coupling: no tendon, no equality constraint
    assert model.ntendon == 0 and model.neq == 0


def test_pad_point_on_hull_and_normal_palmar(model):
    """Pad point on the distal collision geom (mj_geomDistance), hull behind the pad plane."""
    info = hand_info()
    spec = load_shadow_hand_spec()
    for body in DISTAL_BODIES:
        spec.body(body).add_geom(
            name=f"{body}_probe",
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[1e-4, 0, 0],
            pos=spec.site(f"{body}_pad").pos,
            contype=0,
            conaffinity=0,
        )
    probe_model = spec.compile()
    data = mujoco.MjData(probe_model)
    mujoco.mj_forward(probe_model, data)
    for i, body in enumerate(DISTAL_BODIES):
        probe = probe_model.geom(f"{body}_probe").id
        dist = mujoco.mj_geomDistance(
            probe_model, data, probe, distal_collision_geom(probe_model, body), 0.01, None
        )
        assert abs(dist + 1e-4) < 2e-4  # probe centre on the hull surface
        site = info.pad_site[i]
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.site_quat[site])
        normal = rot.reshape(3, 3)[:, 2]
        # flexion axis +x: palmar side is -y of the distal body frame
        assert normal @ np.array([0.0, -1.0, 0.0]) > 0.9
        verts = geom_mesh_vertices_in_body(model, info.distal_geom[i])
        assert ((verts - model.site_pos[site]) @ normal).max() < 2e-4


def test_spec_is_fresh_each_call():
    a = load_shadow_hand_spec()
    a.worldbody.add_body(name="extra")
    b = load_shadow_hand_spec()
    assert b.body("extra") is None


def test_forward_kinematics_matches_mujoco(model):
    arrs = solver_arrays()
    rng = np.random.default_rng(0)
    qpos = rng.uniform(model.jnt_range[:, 0], model.jnt_range[:, 1], size=(4, model.nq))
    xpos, xmat = forward_kinematics(arrs.tree, qpos.astype(np.float32))
    pts, nrm, jp, jn = pad_frames_and_jacobians(arrs.tree, qpos.astype(np.float32))
    data = mujoco.MjData(model)
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    sites = hand_info().pad_site
    for i in range(len(qpos)):
        data.qpos[:] = qpos[i]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        np.testing.assert_allclose(np.asarray(xpos[i]), data.xpos, atol=2e-6)
        np.testing.assert_allclose(np.asarray(xmat[i]).reshape(-1, 9), data.xmat, atol=2e-6)
        np.testing.assert_allclose(np.asarray(pts[i, :5]), data.site_xpos[sites], atol=2e-6)
        np.testing.assert_allclose(
            np.asarray(nrm[i, :5]), data.site_xmat[sites].reshape(-1, 3, 3)[:, :, 2], atol=2e-6
        )
        for k, site in enumerate(sites):
            mujoco.mj_jacSite(model, data, jacp, jacr, site)
            normal = data.site_xmat[site].reshape(3, 3)[:, 2]
            np.testing.assert_allclose(np.asarray(jp[i, k]), jacp, atol=2e-6)
            np.testing.assert_allclose(np.asarray(jn[i, k]), np.cross(jacr.T, normal).T, atol=2e-6)
