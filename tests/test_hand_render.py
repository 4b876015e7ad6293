"""Offscreen picture of the hand holding an object (skipped where no GL backend works)."""

from __future__ import annotations

import matplotlib.image
import numpy as np
import pytest
import trimesh

from patchtree_jax.errors import HandError
from patchtree_jax.hand import HandSolution, hand_info
from patchtree_jax.viz.hand_render import render_hand_grasp


def test_render_hand_grasp_writes_png(tmp_path):
    info = hand_info()
    q = info.q_nominal
    sol = HandSolution(
        feasible=True,
        fingers=("rh_thdistal", "rh_ffdistal", "rh_mfdistal"),
        qpos={n: float(v) for n, v in zip(info.joint_names, q, strict=True)},
        qpos_array=q,
        object_pos=np.array([0.36, -0.02, 0.07]),
        object_quat_wxyz=np.array([1.0, 0.0, 0.0, 0.0]),
        fingertip_error_mm=np.zeros(3),
        normal_error_deg=np.zeros(3),
        penetration_mm=0.0,
        assignments_tried=1,
    )
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=0.03)
    path = tmp_path / "hand.png"
    try:
        render_hand_grasp(
            sol, sphere.vertices, sphere.faces, path, contacts=sphere.vertices[:3], width=160, height=120
        )
    except HandError as exc:  # only a missing GL library skips: a scene that cannot be built fails
        if not str(exc).startswith("offscreen rendering unavailable"):
            raise
        pytest.skip(str(exc))
    image = matplotlib.image.imread(path)
    assert image.shape[:2] == (120, 3 * 160)
    assert image[..., :3].std() > 0.02  # not a blank frame
