"""Invariances and monotonicity of the exact-cone Ferrari–Canny quality (hypothesis property tests).

Each example evaluates a small batch (padded to one compiled bucket), so the kernel compiles once per
contact count.  Slack: the kernel's certified relative tolerance (1e-4) plus float32 rounding.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from patchtree_jax.grasp import grasp_quality

AXES = np.array([0.05, 0.04, 0.03])
RHO = float(np.sqrt(2.0 * np.sum(AXES**2) / 15.0))
BATCH = 24


def grasps(seed: int, m: int, batch: int = BATCH):
    rng = np.random.default_rng(seed)
    ang = 2 * np.pi * (np.arange(m) / m + rng.uniform(-0.15, 0.15, (batch, m)))
    d = np.stack([np.cos(ang), np.sin(ang), rng.uniform(-0.6, 0.6, (batch, m))], -1)
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    p = d * AXES
    n = p / AXES**2
    return p, n / np.linalg.norm(n, axis=-1, keepdims=True)


def close(a, b):
    return np.abs(a - b) <= 2e-4 + 2e-3 * np.maximum(a, b)


SETTINGS = settings(max_examples=6, deadline=None, derandomize=True)


@SETTINGS
@given(seed=st.integers(0, 2**31 - 1))
def test_permutation_and_rotation_invariance(seed):
    p, n = grasps(seed, 3)
    fc, q = grasp_quality(p, n, rho=RHO)
    assert fc.sum() > 0
    perm = np.random.default_rng(seed).permutation(3)
    fc_p, q_p = grasp_quality(p[:, perm], n[:, perm], rho=RHO)
    assert np.all(close(q, q_p))
    rot = Rotation.random(random_state=seed).as_matrix()
    fc_r, q_r = grasp_quality(p @ rot.T, n @ rot.T, rho=RHO)
    assert np.all(close(q, q_r))
    sure = q > 1e-3
    assert np.all(fc_p[sure] & fc_r[sure])


@SETTINGS
@given(seed=st.integers(0, 2**31 - 1), mu1=st.floats(0.05, 0.8), dmu=st.floats(0.01, 0.5))
def test_non_decreasing_in_mu(seed, mu1, dmu):
    p, n = grasps(seed, 3)
    _, q1 = grasp_quality(p, n, mu=mu1, rho=RHO)
    _, q2 = grasp_quality(p, n, mu=mu1 + dmu, rho=RHO)
    assert np.all(q2 >= q1 - (2e-4 + 2e-3 * q1))


@SETTINGS
@given(seed=st.integers(0, 2**31 - 1))
def test_adding_a_contact_never_lowers_quality(seed):
    p, n = grasps(seed, 4)
    _, q3 = grasp_quality(p[:, :3], n[:, :3], rho=RHO)
    _, q4 = grasp_quality(p, n, rho=RHO)
    assert np.all(q4 >= q3 - (2e-4 + 2e-3 * q3))


@SETTINGS
@given(seed=st.integers(0, 2**31 - 1), mu=st.floats(0.1, 1.5))
def test_zero_quality_cases(seed, mu):
    p, n = grasps(seed, 3)
    # two contacts: W spans at most a 5-dimensional affine set
    fc2, q2 = grasp_quality(p[:, :2], n[:, :2], mu=mu, rho=RHO)
    assert not fc2.any() and np.all(q2 == 0)
    # no friction: three wrenches cannot enclose the origin of R^6
    fc0, q0 = grasp_quality(p, n, mu=0.0, rho=RHO)
    assert not fc0.any() and np.all(q0 == 0)
    # every friction cone inside the half-space {f . e > 0}: no force can push along -e
    rng = np.random.default_rng(seed)
    e = rng.normal(size=3)
    e /= np.linalg.norm(e)
    half_angle = 0.95 * (np.pi / 2 - np.arctan(mu))  # cone axis within this angle of e
    v = rng.normal(size=(BATCH, 3, 3))
    v -= (v @ e)[..., None] * e
    v /= np.linalg.norm(v, axis=-1, keepdims=True)
    theta = rng.uniform(0, half_angle, (BATCH, 3))
    nh = np.cos(theta)[..., None] * e + np.sin(theta)[..., None] * v
    fch, qh = grasp_quality(p, nh, mu=mu, rho=RHO)
    assert not fch.any() and np.all(qh == 0)
