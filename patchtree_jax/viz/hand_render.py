"""Offscreen picture of the Shadow Hand holding the object at an IK solution (MuJoCo renderer).

The object mesh is added to the hand's MjSpec as a mesh geom of a body at the solved pose, the
contacts as small red spheres in that body, the joints set from ``HandSolution.qpos``; two views
are rendered side by side and saved as a PNG. Headless: MuJoCo picks its GL backend from
``MUJOCO_GL`` when it is imported (``egl`` on GPU machines, ``osmesa`` or ``egl`` with Mesa's
software driver elsewhere); set it before importing mujoco (``patchtree_jax._gl.choose_offscreen_gl``
does, in the command line, and turns a platform whose library does not load into another or into
``disable``, so that importing mujoco still works).
"""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib.image
import mujoco
import numpy as np

from patchtree_jax._gl import offscreen_gl_unavailable
from patchtree_jax._io import atomic_output
from patchtree_jax.errors import HandError
from patchtree_jax.hand.check import HandSolution
from patchtree_jax.hand.model import load_shadow_hand_spec


def hand_scene_spec(
    solution: HandSolution, vertices: np.ndarray, faces: np.ndarray, contacts: np.ndarray | None = None
) -> mujoco.MjSpec:
    """The hand spec with the object (mesh geom ``object_geom`` in body ``object``, at the solved pose),
    contact markers (``contact_i``, object frame ``contacts [m, 3]`` m) and two lights added."""
    spec = load_shadow_hand_spec()
    spec.add_mesh(
        name="object_mesh",
        uservert=np.asarray(vertices, dtype=np.float64).ravel(),
        userface=np.asarray(faces, dtype=np.int64).ravel(),
    )
    body = spec.worldbody.add_body(name="object", pos=solution.object_pos, quat=solution.object_quat_wxyz)
    body.add_geom(
        name="object_geom",
        type=mujoco.mjtGeom.mjGEOM_MESH,
        meshname="object_mesh",
        rgba=[0.55, 0.75, 0.55, 0.85],
        contype=0,
        conaffinity=0,
    )
    if contacts is not None:
        for i, p in enumerate(np.asarray(contacts, dtype=np.float64)):
            body.add_geom(
                name=f"contact_{i}",
                type=mujoco.mjtGeom.mjGEOM_SPHERE,
                size=[0.0025, 0, 0],
                pos=p,
                rgba=[0.9, 0.1, 0.1, 1.0],
                contype=0,
                conaffinity=0,
            )
    spec.add_texture(
        name="sky",
        type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
        rgb1=[0.75, 0.8, 0.88],
        rgb2=[0.3, 0.35, 0.42],
        width=256,
        height=1536,
    )
    centre = np.asarray(solution.object_pos, dtype=np.float64)
    spec.worldbody.add_light(
        pos=centre + [0.0, -0.3, 0.6], dir=[0.0, 0.45, -0.9], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
    )
    spec.worldbody.add_light(pos=centre + [0.3, 0.3, 0.4], dir=[-0.5, -0.5, -0.7])
    return spec


def render_hand_grasp(
    solution: HandSolution,
    vertices: np.ndarray,
    faces: np.ndarray,
    path: str | os.PathLike[str],
    *,
    contacts: np.ndarray | None = None,
    width: int = 640,
    height: int = 480,
    views: tuple[tuple[float, float], ...] = ((200.0, -35.0), (90.0, -70.0), (300.0, -20.0)),
    distance: float = 0.24,
) -> Path:
    """Render the hand holding the object and save a PNG (views side by side).

    Args:
        solution: the IK solution (joint angles and object pose, world frame of ``right_hand.xml``).
        vertices, faces: the object mesh ``[n, 3]`` (m, object frame) and ``[f, 3]``.
        path: output PNG path (written atomically).
        contacts: ``[m, 3]`` object-frame contact points drawn as red dots.
        width, height: pixels of each view.
        views: (azimuth, elevation) in degrees of each view's camera, looking at the object.
        distance: camera distance (m).
    """
    unavailable = offscreen_gl_unavailable()
    if unavailable is not None:  # MUJOCO_GL=disable, set by choose_offscreen_gl for lack of a library
        raise HandError(f"offscreen rendering unavailable: {unavailable}")
    spec = hand_scene_spec(solution, vertices, faces, contacts)
    spec.visual.global_.offwidth = max(width, 640)
    spec.visual.global_.offheight = max(height, 480)
    try:
        model = spec.compile()
    except Exception as exc:
        raise HandError(f"cannot build the hand picture scene: {exc}") from exc
    data = mujoco.MjData(model)
    for name, value in solution.qpos.items():
        data.qpos[model.joint(name).qposadr[0]] = value
    mujoco.mj_forward(model, data)
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.lookat[:] = solution.object_pos
    camera.distance = distance
    images = []
    try:
        renderer = mujoco.Renderer(model, height=height, width=width)
    except Exception as exc:
        raise HandError(
            f"offscreen rendering unavailable (MUJOCO_GL={os.environ.get('MUJOCO_GL')}): {exc}"
        ) from exc
    try:
        for azimuth, elevation in views:
            camera.azimuth, camera.elevation = azimuth, elevation
            renderer.update_scene(data, camera=camera)
            images.append(renderer.render().copy())
    finally:
        renderer.close()
    picture = np.concatenate(images, axis=1)
    target = Path(path)
    with atomic_output(target) as tmp:
        matplotlib.image.imsave(tmp, picture)
    return target
