"""``grasp_quality(..., devices=N)``: the batch sharded over N (simulated) devices gives the same results."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

_SCRIPT = r"""
import json
import jax
import numpy as np
from patchtree_jax.errors import ParameterError
from patchtree_jax.grasp import grasp_quality
assert jax.device_count() == 4, jax.devices()
rng = np.random.default_rng(0)
d = rng.normal(size=(203, 3, 3)); d /= np.linalg.norm(d, axis=-1, keepdims=True)
ax = np.array([0.05, 0.04, 0.03]); p = d * ax; n = p / ax**2
one = grasp_quality(p, n, rho=0.03, return_info=True)
four = grasp_quality(p, n, rho=0.03, devices=4, return_info=True)
same = all(np.array_equal(getattr(one, f), getattr(four, f))
           for f in ("force_closure", "quality", "lower", "upper", "converged", "iterations"))
try:
    grasp_quality(p, n, devices=5)
    refused = False
except ParameterError:
    refused = True
print(json.dumps(dict(same=same, refused=refused, n_fc=int(one.force_closure.sum()))))
"""


@pytest.mark.slow  # compiles the kernel once per simulated device (several minutes on 2 cores)
def test_sharded_results_identical_to_one_device():
    env = dict(os.environ, JAX_PLATFORMS="cpu", XLA_FLAGS="--xla_force_host_platform_device_count=4")
    res = subprocess.run(
        [sys.executable, "-c", _SCRIPT], capture_output=True, text=True, env=env, timeout=600
    )
    assert res.returncode == 0, res.stderr[-3000:]
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["same"] and out["refused"] and out["n_fc"] > 10
