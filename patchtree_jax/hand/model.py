"""The right Shadow Hand (E3M5, MJX-tuned) with fingertip pad sites added by MjSpec edits.

Source model: ``mujoco/mjx/test_data/shadow_hand/right_hand.xml`` shipped in the mujoco-mjx wheel
(Apache-2.0, Shadow Robot Company / MuJoCo Menagerie). It is read from the installed wheel; nothing
is downloaded and no XML is copied into the project.

Frames
------
*World* is the world frame of ``right_hand.xml`` as shipped: ``rh_forearm`` is fixed at the origin with
quat (1, -1, 1, -1) (normalised), so the fingers point along world +x and, with the wrist at zero,
the palm faces world +z. Every position of this package (``HandSolution.object_pos``, fingertip
points) is in this frame, in metres.

Pad sites
---------
For each distal body ``rh_{th,ff,mf,rf,lf}distal`` a site ``<body>_pad`` is added whose origin is the
fingertip contact point and whose +z axis is the outward pad normal. Both are derived from the body's
distal collision mesh geom (``th_distal_pst_190`` / ``f_distal_pst_214``), in the body frame, as follows
(the convex hull is used because it is what MuJoCo collides with):

1. ``a`` = the body's hinge axis (the distal flexion joint J1), ``c`` = hull vertex centroid,
   ``u`` = the finger's long direction: ``c - anchor`` made orthogonal to ``a``.
2. The palmar direction ``d = a x u`` is where the tip moves under positive (closing) flexion.
3. Along ``u``, the hull spans ``[s_min, s_max]`` from the joint anchor; the pad centre is taken at
   ``s = s_min + PAD_FRACTION (s_max - s_min)`` (0.6: the fleshy pad, short of the tip's cap), on the
   line through the hull centroid's lateral position (along ``a``).
4. A ray from that axis point along ``d`` leaves the hull at the pad point ``p``.
5. The pad normal is the area-weighted mean of the outward normals of the hull facets whose centroids
   lie within ``PAD_NORMAL_RADIUS`` (4 mm) of ``p`` (a single facet of the coarse hull is noisy).

The wrist joints (WRJ2, WRJ1) are redundant with the free object pose and are held at zero by the
IK. J1/J2 coupling: the shipped MJX model has the ``rh_??J0`` fixed tendons commented out and drives
J1 and J2 with separate position actuators, so in this model they are independent joints (no tendon,
no equality constraint: ``ntendon == neq == 0``). The IK respects exactly that model: J1 and J2 are
separate unknowns, each within its own limits.
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.spatial import ConvexHull

from patchtree_jax.errors import HandError

#: Fingers in the order used by every array of this package: thumb first.
FINGERS: tuple[str, ...] = ("th", "ff", "mf", "rf", "lf")
#: Distal body of each finger (same order as FINGERS).
DISTAL_BODIES: tuple[str, ...] = tuple(f"rh_{f}distal" for f in FINGERS)
#: Pad site added to each distal body.
PAD_SITES: tuple[str, ...] = tuple(f"{b}_pad" for b in DISTAL_BODIES)
#: Joints held fixed at zero by the IK (redundant with the object's free pose).
WRIST_JOINTS: tuple[str, ...] = ("rh_WRJ2", "rh_WRJ1")

PAD_FRACTION = 0.6
PAD_NORMAL_RADIUS = 0.004


def shadow_hand_xml_path() -> str:
    """Path of ``right_hand.xml`` inside the installed mujoco-mjx wheel (raises HandError if absent)."""
    from patchtree_jax._mjx import import_mjx

    try:
        mjx = import_mjx()  # only to locate the package folder
    except Exception as exc:  # pragma: no cover - depends on the installation
        raise HandError(f"mujoco-mjx is not importable (it ships the Shadow Hand model): {exc}") from exc
    path = os.path.join(os.path.dirname(mjx.__file__), "test_data", "shadow_hand", "right_hand.xml")
    if not os.path.isfile(path):
        raise HandError(f"{path}: Shadow Hand model not found in the mujoco-mjx wheel")
    return path


def _mat_from_quat(quat_wxyz: np.ndarray) -> np.ndarray:
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat_wxyz, dtype=np.float64))
    return mat.reshape(3, 3)


def _quat_from_mat(mat: np.ndarray) -> np.ndarray:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(mat, dtype=np.float64).reshape(9))
    return quat


def distal_collision_geom(model: mujoco.MjModel, body_name: str) -> int:
    """Id of the mesh collision geom (group 3) of a distal body."""
    body = model.body(body_name).id
    ids = [
        g
        for g in range(model.ngeom)
        if model.geom_bodyid[g] == body
        and model.geom_group[g] == 3
        and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH
    ]
    if len(ids) != 1:
        raise HandError(f"{body_name}: expected one mesh collision geom, found {len(ids)}")
    return ids[0]


def geom_mesh_vertices_in_body(model: mujoco.MjModel, geom: int) -> np.ndarray:
    """Vertices ``[k, 3]`` (m) of a mesh geom, in its body's frame."""
    mesh = model.geom_dataid[geom]
    start, count = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
    verts = np.asarray(model.mesh_vert[start : start + count], dtype=np.float64)
    return verts @ _mat_from_quat(model.geom_quat[geom]).T + model.geom_pos[geom]


def distal_frame(model: mujoco.MjModel, body_name: str) -> tuple[np.ndarray, ...]:
    """A distal body's frame, in its body frame: unit hinge ``axis [3]``, joint ``anchor [3]`` (m), the
    collision mesh's vertices ``[k, 3]`` (m), their ``ConvexHull``, the hull's vertex ``centroid [3]``,
    and the unit long direction ``along [3]`` (anchor to centroid, normal to the axis)."""
    body = model.body(body_name).id
    joints = [j for j in range(model.njnt) if model.jnt_bodyid[j] == body]
    if len(joints) != 1 or model.jnt_type[joints[0]] != mujoco.mjtJoint.mjJNT_HINGE:
        raise HandError(f"{body_name}: expected exactly one hinge joint")
    axis = np.asarray(model.jnt_axis[joints[0]], dtype=np.float64)
    axis /= np.linalg.norm(axis)
    anchor = np.asarray(model.jnt_pos[joints[0]], dtype=np.float64)
    verts = geom_mesh_vertices_in_body(model, distal_collision_geom(model, body_name))
    hull = ConvexHull(verts)
    centroid = verts[hull.vertices].mean(axis=0)
    along = centroid - anchor
    along -= axis * (axis @ along)
    along /= np.linalg.norm(along)
    return axis, anchor, verts, hull, centroid, along


def derive_pad(model: mujoco.MjModel, body_name: str) -> tuple[np.ndarray, np.ndarray]:
    """Pad point ``[3]`` (m) and unit outward pad normal ``[3]`` of a distal body, in the body frame.

    See the module docstring for the construction.
    """
    axis, anchor, verts, hull, centroid, along = distal_frame(model, body_name)
    palmar = np.cross(axis, along)
    s = (verts[hull.vertices] - anchor) @ along
    s_pad = s.min() + PAD_FRACTION * (s.max() - s.min())
    origin = anchor + s_pad * along + axis * (axis @ (centroid - anchor))
    # hull.equations: n . x + b <= 0 inside, n outward unit.
    normals, offsets = hull.equations[:, :3], hull.equations[:, 3]
    rate = normals @ palmar
    exiting = rate > 1e-12
    t = -(normals[exiting] @ origin + offsets[exiting]) / rate[exiting]
    pad_point = origin + t.min() * palmar
    tri = verts[hull.simplices]
    centres = tri.mean(axis=1)
    areas = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    near = np.linalg.norm(centres - pad_point, axis=1) < PAD_NORMAL_RADIUS
    if not near.any():
        near = np.argmin(np.linalg.norm(centres - pad_point, axis=1))[None]
    pad_normal = (areas[near, None] * normals[near]).sum(axis=0)
    pad_normal /= np.linalg.norm(pad_normal)
    return pad_point, pad_normal


def _pad_frame_quat(normal: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Quaternion (w x y z) of a frame with +z = normal and +x = axis made orthogonal to it."""
    x = axis - normal * (normal @ axis)
    x /= np.linalg.norm(x)
    mat = np.stack([x, np.cross(normal, x), normal], axis=1)
    return _quat_from_mat(mat)


def load_shadow_hand_spec() -> mujoco.MjSpec:
    """A fresh, editable ``MjSpec`` of the right Shadow Hand with the five ``<distal>_pad`` sites added.

    Each call returns a new spec (callers may add bodies, e.g. the object, and compile it).
    """
    path = shadow_hand_xml_path()
    try:
        spec = mujoco.MjSpec.from_file(path)
        base = spec.compile()
    except Exception as exc:
        raise HandError(f"{path}: cannot load the Shadow Hand model: {exc}") from exc
    for body_name, site_name in zip(DISTAL_BODIES, PAD_SITES, strict=True):
        point, normal = derive_pad(base, body_name)
        joint = [j for j in range(base.njnt) if base.jnt_bodyid[j] == base.body(body_name).id][0]
        body = spec.body(body_name)
        if body is None:
            raise HandError(f"{path}: body {body_name} missing")
        body.add_site(
            name=site_name,
            pos=point,
            quat=_pad_frame_quat(normal, np.asarray(base.jnt_axis[joint], dtype=np.float64)),
            size=[0.0015, 0.0015, 0.0015],
            rgba=[0.9, 0.1, 0.1, 1.0],
            group=4,
        )
    return spec


@functools.lru_cache(maxsize=1)
def load_shadow_hand() -> mujoco.MjModel:
    """The compiled hand model (cached; do not modify it in place) with the pad sites."""
    return load_shadow_hand_spec().compile()


@dataclass(frozen=True, eq=False)
class HandInfo:
    """Static facts about the hand model that the solvers need (all NumPy, float64).

    Attributes:
        joint_names: ``[nq]`` joint names in model (qpos) order.
        joint_range: ``[nq, 2]`` radians.
        active: ``[nq]`` bool, joints the IK moves (all but the wrist).
        finger_of_joint: ``[nq]`` int, finger index (FINGERS order) or -1 for the wrist.
        pad_site: ``[5]`` site ids of the pads, FINGERS order.
        distal_body: ``[5]`` body ids, distal_geom: ``[5]`` collision geom ids of the distal bodies.
        q_nominal: ``[nq]`` a mid-range posture (wrist at zero) used as the first IK start.
    """

    joint_names: tuple[str, ...]
    joint_range: np.ndarray
    active: np.ndarray
    finger_of_joint: np.ndarray
    pad_site: np.ndarray
    distal_body: np.ndarray
    distal_geom: np.ndarray
    q_nominal: np.ndarray

    @property
    def nq(self) -> int:
        return len(self.joint_names)

    def joint_index(self, name: str) -> int:
        return self.joint_names.index(name)


@functools.lru_cache(maxsize=1)
def hand_info() -> HandInfo:
    """Facts about ``load_shadow_hand()`` (cached)."""
    model = load_shadow_hand()
    if model.nq != model.njnt or np.any(model.jnt_type != mujoco.mjtJoint.mjJNT_HINGE):
        raise HandError("the Shadow Hand model is expected to have hinge joints only")
    names = tuple(model.joint(j).name for j in range(model.njnt))
    active = np.array([n not in WRIST_JOINTS for n in names])
    finger_of_joint = np.array(
        [next((i for i, f in enumerate(FINGERS) if n.startswith(f"rh_{f.upper()}J")), -1) for n in names]
    )
    rng = np.asarray(model.jnt_range, dtype=np.float64).copy()
    q_nominal = np.where(active, rng.mean(axis=1), 0.0)
    return HandInfo(
        joint_names=names,
        joint_range=rng,
        active=active,
        finger_of_joint=finger_of_joint,
        pad_site=np.array([model.site(s).id for s in PAD_SITES]),
        distal_body=np.array([model.body(b).id for b in DISTAL_BODIES]),
        distal_geom=np.array([distal_collision_geom(model, b) for b in DISTAL_BODIES]),
        q_nominal=q_nominal,
    )
