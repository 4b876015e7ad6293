"""A hand-set grasp for tests and benchmarks that need no planner: fingers closed on a sphere.

The thumb, first and middle fingers are driven to fixed flexion set-points in zero gravity around
a sphere placed between them; after the motion settles, the configuration, the object pose and
the mean contact point of each distal body (with the sphere's exact outward normal there) form a
grasp in the same form as a planned one (object-frame contacts + a hand solution).
"""

from __future__ import annotations

from types import SimpleNamespace

import mujoco
import numpy as np
import trimesh

from patchtree_jax.errors import SimulationError
from patchtree_jax.sim.scene import SimScene, build_scene

#: Closing set-points (rad) of the thumb, first and middle fingers; other actuators at zero.
CLOSING_CTRL = {
    "rh_A_THJ5": 0.5,
    "rh_A_THJ4": 1.2,
    "rh_A_THJ1": 0.3,
    "rh_A_FFJ3": 0.9,
    "rh_A_FFJ2": 0.5,
    "rh_A_FFJ1": 0.3,
    "rh_A_MFJ3": 0.9,
    "rh_A_MFJ2": 0.5,
    "rh_A_MFJ1": 0.3,
}
DEMO_FINGERS = ("rh_thdistal", "rh_ffdistal", "rh_mfdistal")


def sphere_arrays(radius: float, subdivisions: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Icosphere vertices ``[n, 3]`` (m, centred) and faces ``[f, 3]``."""
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return np.asarray(sphere.vertices), np.asarray(sphere.faces, dtype=np.int64)


def sphere_scene(radius: float = 0.03, mass: float = 0.1, **kwargs) -> SimScene:
    """The scene with a solid sphere of ``radius`` (m) and ``mass`` (kg) as the object."""
    vertices, faces = sphere_arrays(radius)
    return build_scene(vertices, faces, mass, np.eye(3) * 0.4 * mass * radius**2, **kwargs)


def closed_hand_sphere_grasp(
    scene: SimScene,
    *,
    start=(0.37, -0.04, 0.055),
    settle_steps: int = 1500,
    hull_normals: bool = False,
) -> SimpleNamespace:
    """Close thumb, first and middle fingers on the scene's sphere (zero gravity, MuJoCo C).

    Args:
        hull_normals: take each contact normal from the simulated contacts (the collision hull's
            facet there) instead of the exact sphere's normal at the mean contact point. A coarse
            hull (32 vertices) is up to ~30° off the sphere; a point-like fingertip (capsule) on
            one facet then pushes outside the friction cone the controller assumes.

    Returns a namespace with ``points``, ``normals`` ``[3, 3]`` (object frame) and ``hand``
    (``feasible``, ``fingers``, ``qpos`` by joint name, ``object_pos``, ``object_quat_wxyz``).
    """
    model = scene.model
    data = mujoco.MjData(model)
    a = scene.object_qpos_adr
    data.qpos[a : a + 3] = start
    names = [model.actuator(i).name for i in range(model.nu)]
    for name, value in CLOSING_CTRL.items():
        data.ctrl[names.index(name)] = value
    gravity = model.opt.gravity.copy()
    model.opt.gravity[:] = 0.0
    try:
        for _ in range(settle_steps):
            mujoco.mj_step(model, data)
    finally:
        model.opt.gravity[:] = gravity
    mujoco.mj_forward(model, data)
    pos = data.qpos[a : a + 3].copy()
    quat = data.qpos[a + 3 : a + 7].copy()
    rot = data.xmat[scene.object_body].reshape(3, 3)
    points, normals = [], []
    for body_name in DEMO_FINGERS:
        body = model.body(body_name).id
        contacts = [
            c
            for c in data.contact[: data.ncon]
            if body in (model.geom_bodyid[c.geom1], model.geom_bodyid[c.geom2])
            and scene.object_body in (model.geom_bodyid[c.geom1], model.geom_bodyid[c.geom2])
        ]
        if not contacts:
            raise SimulationError(f"{body_name} did not close on the sphere")
        local = (np.mean([c.pos for c in contacts], axis=0) - pos) @ rot
        points.append(local)
        if hull_normals:
            # contact frame x: normal from geom1 to geom2; outward from the object
            outward = [
                c.frame[:3] * (1.0 if model.geom_bodyid[c.geom1] == scene.object_body else -1.0)
                for c in contacts
            ]
            normal = np.mean(outward, axis=0) @ rot
        else:
            normal = local
        normals.append(normal / np.linalg.norm(normal))
    hand = SimpleNamespace(
        feasible=True,
        fingers=DEMO_FINGERS,
        qpos={
            name: float(data.qpos[adr])
            for name, adr in zip(scene.hand_joint_names, scene.hand_qpos_adr, strict=True)
        },
        object_pos=pos,
        object_quat_wxyz=quat,
    )
    return SimpleNamespace(points=np.array(points), normals=np.array(normals), hand=hand)
