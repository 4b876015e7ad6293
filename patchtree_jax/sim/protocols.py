"""The simulated tests of Section VI, run as one batch of rollouts per object.

Every test starts from the grasp execution of ``controller.grasp_command`` (hand at the IK
solution, fingers commanded past contact so that the contact forces balance the weight, joint
impedance thereafter), lets it settle for ``settle_time`` with no disturbance, and takes the
object's pose relative to the palm at that moment as the reference. During the first ``weight_ramp``
seconds of the settle a force on the object carrying its weight fades linearly to zero (the load
ramp of ``disturbance``): the fingers close on the object before they take its weight, as a hand
lifting it would. Without it (``weight_ramp = 0``) the full weight lands at ``t = 0`` on fingers that
are still up to ~1.5 mm from the hull (the IK tolerates 2 mm), and the impact shifts the grasp.
Then, per rollout:

* Resisted force (Fig. 5(c)): a force on the object's centre of mass along one of ``n_directions``
  directions grows linearly from zero (``force_rate`` N/s). Slip: the object has moved more than
  ``slip_distance`` (5 mm) or turned more than ``slip_angle`` (10°) relative to the palm. The
  largest force held is the ramp's value at the last record before slip (resolution
  ``force_rate * record_every * timestep``); a grasp still holding at the end reports the final
  value as a lower bound (``held_to_end``).
* Shake (Fig. 6): the mount accelerates along world y or z as ``A(t) sin(2 pi f t)`` with an
  amplitude growing at ``shake_rate`` up to ``shake_max``. The extreme accelerations held are the
  most negative and most positive mount accelerations (sampled every step) before the slip
  criterion is first met; ``dropped``: the object ends more than ``drop_distance`` (2 cm) from
  its reference (it fell out of the hand).
* Six-direction test (DexGraspBench / BODex ``fc`` evaluation): gravity is cancelled (the mount
  in free fall from the start, as their force-closure test runs without gravity; the fingers then
  squeeze with the grip's total normal force as internal forces only, with no weight to carry:
  ``GraspCommand.ctrl_free_fall``), a constant force of magnitude
  ``10 m/s² x object mass`` is applied along each of -x, +x, -y, +y, -z, +z (world) for 2 s, one
  direction per rollout; success if the object stays within 5 cm and 15° of its reference in every
  direction. (Before the seventeenth session the fingers kept the set-points that carry the weight:
  in free fall they pushed the object up by its weight, a 19.8 m/s² test along +z, 0.2 along -z.)
  (DexGraspBench: ``10 * external_force_direction * obj_mass``, 2 s, thresholds
  ``trans_thre`` 0.05 m and ``angle_thre`` 15°.)
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import mujoco
import numpy as np

from patchtree_jax.errors import SimulationError
from patchtree_jax.sim.controller import GraspCommand
from patchtree_jax.sim.disturbance import Disturbance, mount_acceleration
from patchtree_jax.sim.rollout import Trace, rollout
from patchtree_jax.sim.scene import FINGER_DISTALS, SimScene

AXES = {"x": np.array([1.0, 0.0, 0.0]), "y": np.array([0.0, 1.0, 0.0]), "z": np.array([0.0, 0.0, 1.0])}
SIX_DIRECTIONS = np.array(
    [[-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0], [0, 0, -1], [0, 0, 1]], dtype=np.float64
)
GRAVITY = np.array([0.0, 0.0, -9.81])


@dataclass(frozen=True)
class ProtocolConfig:
    """Parameters of the tests (SI units). ``ProtocolConfig.quick()`` is the small CI configuration."""

    settle_time: float = 0.4
    weight_ramp: float = 0.2
    n_directions: int = 26
    force_max: float = 20.0
    ramp_time: float = 2.5
    shake_axes: tuple[str, ...] = ("y", "z")
    shake_freq: float = 3.0
    shake_max: float = 15.0
    slip_distance: float = 0.005
    slip_angle_deg: float = 10.0
    drop_distance: float = 0.02
    six_accel: float = 10.0
    six_hold: float = 2.0
    six_distance: float = 0.05
    six_angle_deg: float = 15.0
    record_every: int = 5

    @staticmethod
    def quick() -> ProtocolConfig:
        return ProtocolConfig(
            settle_time=0.3, weight_ramp=0.15, n_directions=6, ramp_time=1.0, shake_freq=4.0, six_hold=0.5
        )

    @property
    def force_rate(self) -> float:
        return self.force_max / self.ramp_time

    @property
    def shake_rate(self) -> float:
        return self.shake_max / self.ramp_time

    @property
    def duration(self) -> float:
        return self.settle_time + max(self.ramp_time, self.six_hold)


def sphere_directions(n: int) -> np.ndarray:
    """``[n, 3]`` unit directions: the 26 of the cube's faces, edges and corners for n = 26,
    the six axes for n = 6, else a Fibonacci sphere."""
    if n == 6:
        return SIX_DIRECTIONS.copy()
    if n == 26:
        grid = np.stack(np.meshgrid([-1, 0, 1], [-1, 0, 1], [-1, 0, 1], indexing="ij"), -1).reshape(-1, 3)
        grid = grid[np.any(grid != 0, axis=1)].astype(np.float64)
        return grid / np.linalg.norm(grid, axis=1, keepdims=True)
    if n < 4:
        raise SimulationError(f"need at least 4 force directions, got {n}")
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    phi = np.pi * (1 + 5**0.5) * k
    r = np.sqrt(1 - z**2)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


@dataclass(frozen=True)
class BatchLayout:
    """Which rollouts of the batch belong to which grasp and test."""

    grasp: np.ndarray  # [B] grasp index
    kind: np.ndarray  # [B] 0 resisted force, 1 shake, 2 six-direction
    direction: np.ndarray  # [B, 3] force direction or shake axis
    axis_name: list[str]  # [B] shake axis name ('' otherwise)


def build_batch(scene: SimScene, commands: list[GraspCommand], config: ProtocolConfig):
    """Initial states, set-points, disturbances and layout of all rollouts of all grasps."""
    directions = sphere_directions(config.n_directions)
    mass = scene.object_mass
    parts, layout_grasp, layout_kind, layout_dir, names = [], [], [], [], []
    t0 = config.settle_time
    for gi, _ in enumerate(commands):
        nd = len(directions)
        d = Disturbance.none(nd, t0)
        parts.append(replace(d, force_dir=directions.copy(), force_rate=np.full(nd, config.force_rate)))
        layout_kind += [0] * nd
        layout_dir += list(directions)
        names += [""] * nd
        na = len(config.shake_axes)
        axes = np.array([AXES[a] for a in config.shake_axes])
        d = Disturbance.none(na, t0)
        parts.append(
            replace(
                d,
                accel_axis=axes,
                accel_rate=np.full(na, config.shake_rate),
                accel_max=np.full(na, config.shake_max),
                accel_freq=np.full(na, config.shake_freq),
            )
        )
        layout_kind += [1] * na
        layout_dir += list(axes)
        names += list(config.shake_axes)
        d = Disturbance.none(6, t0)
        parts.append(
            replace(
                d,
                force_dir=SIX_DIRECTIONS.copy(),
                force_const=np.full(6, config.six_accel * mass),
                accel_const=np.tile(GRAVITY, (6, 1)),
                accel_const_start=np.zeros(6),  # free fall from the start: settled without weight
            )
        )
        layout_kind += [2] * 6
        layout_dir += list(SIX_DIRECTIONS)
        names += [""] * 6
        layout_grasp += [gi] * (nd + na + 6)
    disturbance = Disturbance.concatenate(parts)
    grasp = np.array(layout_grasp)
    kind = np.array(layout_kind)
    free_fall = kind == 2
    if config.weight_ramp > 0:
        if config.weight_ramp > config.settle_time:
            raise SimulationError("weight_ramp must not exceed settle_time")
        weight = mass * np.asarray(scene.model.opt.gravity, dtype=np.float64)
        disturbance = replace(  # in free fall there is no weight to carry while the fingers close
            disturbance,
            lift_force=np.where(free_fall[:, None], 0.0, -weight),
            lift_time=np.full(disturbance.batch, float(config.weight_ramp)),
        )
    qpos = np.stack([c.qpos for c in commands])[grasp]
    hold = np.stack([c.ctrl for c in commands])
    weightless = np.stack([c.ctrl if c.ctrl_free_fall is None else c.ctrl_free_fall for c in commands])
    ctrl = np.where(free_fall[:, None], weightless[grasp], hold[grasp])
    layout = BatchLayout(grasp, kind, np.array(layout_dir), names)
    return qpos, ctrl, disturbance, layout


def relative_motion(scene: SimScene, trace: Trace, t_ref: float) -> tuple[np.ndarray, np.ndarray, int]:
    """Object displacement ``[B, T]`` (m) and rotation ``[B, T]`` (rad) relative to the palm, from the
    pose at the first record at or after ``t_ref``, and that record's index."""
    ref = int(np.searchsorted(trace.time, t_ref - 1e-9))
    if ref >= len(trace.time):
        ref = len(trace.time) - 1
    pos = trace.sensordata[:, :, scene.sensor_object_pos]
    quat = trace.sensordata[:, :, scene.sensor_object_quat]
    quat = quat / np.linalg.norm(quat, axis=-1, keepdims=True)
    disp = np.linalg.norm(pos - pos[:, ref : ref + 1], axis=-1)
    dot = np.abs(np.einsum("btk,bk->bt", quat, quat[:, ref]))
    angle = 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))
    return disp, angle, ref


def first_true(mask: np.ndarray) -> np.ndarray:
    """Index of the first True along the last axis, ``mask.shape[-1]`` where none."""
    any_ = mask.any(axis=-1)
    return np.where(any_, mask.argmax(axis=-1), mask.shape[-1])


def analyse(
    scene: SimScene, trace: Trace, disturbance: Disturbance, layout: BatchLayout, config: ProtocolConfig
):
    """Per-rollout outcomes of a (possibly partial) trace.

    Returns a dict of ``[B]`` arrays: ``slip_record`` (first slipped record, T if none), ``decided``,
    ``held_force`` (N), ``accel_held`` ``[B, 2]`` (m/s², negative and positive extremes),
    ``accel_at_slip``, ``dropped``, ``six_ok``, ``touch_settled`` ``[B, 5]`` (N, per finger at the
    reference), ``peak_normal_force`` (N, largest total fingertip normal force before the slip: how
    far the impedance raised the grip).
    """
    disp, angle, ref = relative_motion(scene, trace, config.settle_time)
    time = trace.time
    after = time[None, :] >= time[ref]
    slipped = after & ((disp > config.slip_distance) | (angle > np.deg2rad(config.slip_angle_deg)))
    slip = first_true(slipped)
    n_t = len(time)
    last_ok = np.clip(slip - 1, 0, n_t - 1)
    t_ok = time[last_ok]
    elapsed = np.maximum(t_ok - config.settle_time, 0.0)
    held_force = np.where(layout.kind == 0, disturbance.force_rate * elapsed, np.nan)
    # extremes of the mount acceleration along the axis, sampled every step up to the slip
    dt = scene.timestep
    steps = np.arange(int(round(config.settle_time / dt)), int(round(time[-1] / dt)) + 1) * dt
    params = disturbance.as_dict()
    accel = np.stack([mount_acceleration(params, np.full(disturbance.batch, t)) for t in steps], axis=1)
    along = np.einsum("btk,bk->bt", accel, layout.direction)
    t_slip = np.where(slip < n_t, time[np.minimum(slip, n_t - 1)], np.inf)
    valid = steps[None, :] < t_slip[:, None]
    neg = np.where(valid, along, 0.0).min(axis=1, initial=0.0)
    pos = np.where(valid, along, 0.0).max(axis=1, initial=0.0)
    accel_held = np.where((layout.kind == 1)[:, None], np.stack([neg, pos], axis=1), np.nan)
    slip_step = np.clip(np.searchsorted(steps, t_slip), 0, len(steps) - 1)
    accel_at_slip = np.where(
        (layout.kind == 1) & (slip < n_t), along[np.arange(len(slip)), slip_step], np.nan
    )
    dropped = (disp[:, -1] > config.drop_distance) | (disp.max(axis=1) > 2 * config.drop_distance)
    six_bad = after & ((disp > config.six_distance) | (angle > np.deg2rad(config.six_angle_deg)))
    six_bad &= time[None, :] <= config.settle_time + config.six_hold
    six_ok = ~six_bad.any(axis=1)
    end = time[-1]
    decided = np.where(
        layout.kind == 0,
        slip < n_t,
        np.where(
            layout.kind == 1,
            dropped | (end >= config.settle_time + config.ramp_time),
            ~six_ok | (end >= config.settle_time + config.six_hold),
        ),
    )
    touch = trace.sensordata[:, ref, scene.sensor_touch]
    total_touch = trace.sensordata[:, :, scene.sensor_touch].sum(axis=-1)  # [B, T]
    before = after & (np.arange(n_t)[None, :] < slip[:, None])
    peak_touch = np.where(before, total_touch, 0.0).max(axis=1)
    return {
        "peak_normal_force": peak_touch,
        "slip_record": slip,
        "held_to_end": slip >= n_t,
        "decided": decided,
        "held_force": held_force,
        "accel_held": accel_held,
        "accel_at_slip": accel_at_slip,
        "dropped": dropped,
        "six_ok": six_ok,
        "touch_settled": touch,
        "displacement": disp,
    }


def settle_displacement(scene: SimScene, command: GraspCommand, trace: Trace, row: int, ref: int) -> float:
    """How far (m) the object moved relative to the palm during the grasp execution: from its planned
    pose (``command.qpos``, the IK solution) to its pose at the reference record ``ref`` of ``row``.
    A large value means the object settled into a grasp other than the planned one."""
    data = mujoco.MjData(scene.model)
    data.qpos[:] = command.qpos
    mujoco.mj_forward(scene.model, data)
    planned = np.asarray(data.sensordata[scene.sensor_object_pos], dtype=np.float64)
    return float(np.linalg.norm(trace.sensordata[row, ref, scene.sensor_object_pos] - planned))


def run_protocols(
    scene: SimScene,
    commands: list[GraspCommand],
    config: ProtocolConfig | None = None,
    *,
    backend: str = "auto",
    devices: int | None = None,
    progress: bool = False,
) -> tuple[list[dict], Trace, BatchLayout, Disturbance]:
    """Run resisted-force, shake and six-direction tests of every grasp in one batch.

    Returns one result dict per grasp (``axes``, ``max_resisted_force``, ``six_direction_success``,
    ``contact_forces``, ``settle_displacement_mm``, ``slip_distance_mm``, ``unloaded_fingers``: the planned
    fingers carrying under a tenth of their commanded normal force, ``executed_as_planned``), the trace,
    the batch layout
    and the disturbances.
    """
    config = config or ProtocolConfig()
    if not commands:
        raise SimulationError("no grasp to simulate")
    qpos, ctrl, disturbance, layout = build_batch(scene, commands, config)

    def stop(trace: Trace) -> np.ndarray:
        if trace.time[-1] < config.settle_time:
            return np.zeros(len(qpos), dtype=bool)
        return analyse(scene, trace, disturbance, layout, config)["decided"]

    trace = rollout(
        scene,
        qpos,
        ctrl,
        disturbance,
        duration=config.duration,
        record_every=config.record_every,
        backend=backend,
        devices=devices,
        stop=stop,
        progress=progress,
    )
    # The rollout runs in whole chunks and may overshoot the protocol's duration by up to a chunk (1.5 s
    # instead of 1.3 s quick), with the ramps going on past their ends: analyse the protocol's window only.
    within = trace.time <= config.duration + 1e-9
    if not within.all() and within.any():
        trace = replace(trace, time=trace.time[within], sensordata=trace.sensordata[:, within])
    out = analyse(scene, trace, disturbance, layout, config)
    ref = min(int(np.searchsorted(trace.time, config.settle_time - 1e-9)), len(trace.time) - 1)
    results = []
    for gi, cmd in enumerate(commands):
        sel = layout.grasp == gi
        res_idx = np.nonzero(sel & (layout.kind == 0))[0]
        shake_idx = np.nonzero(sel & (layout.kind == 1))[0]
        six_idx = np.nonzero(sel & (layout.kind == 2))[0]
        settle_mm = 1e3 * settle_displacement(scene, cmd, trace, res_idx[0], ref)
        touch = out["touch_settled"][res_idx[0]]
        unloaded = [  # planned fingers that carry less than a tenth of their commanded normal force
            name
            for name, force in zip(cmd.fingers, cmd.normal_forces, strict=True)
            if not touch[FINGER_DISTALS.index(name)] >= 0.1 * force
        ]
        axes = [
            {
                "axis": layout.axis_name[i],
                "max_held_accel": [float(out["accel_held"][i, 0]), float(out["accel_held"][i, 1])],
                "dropped": bool(out["dropped"][i]),
                "slipped": bool(not out["held_to_end"][i]),
                "accel_at_slip": None
                if np.isnan(out["accel_at_slip"][i])
                else float(out["accel_at_slip"][i]),
            }
            for i in shake_idx
        ]
        forces = [
            {
                "direction": [float(v) for v in layout.direction[i]],
                "force": float(out["held_force"][i]),
                "held_to_end": bool(out["held_to_end"][i]),
                "peak_normal_force": float(out["peak_normal_force"][i]),
            }
            for i in res_idx
        ]
        results.append(
            {
                "axes": axes,
                "max_resisted_force": forces,
                "six_direction_success": bool(out["six_ok"][six_idx].all()),
                "six_direction_ok": [bool(v) for v in out["six_ok"][six_idx]],
                "contact_forces": {
                    "commanded_normal": [float(v) for v in cmd.normal_forces],
                    "settled_touch_by_finger": [float(v) for v in out["touch_settled"][res_idx[0]]],
                    "saturated": cmd.saturated,
                    "squeeze": cmd.squeeze,
                    "least_balancing_normal": cmd.least_normal_force,
                },
                "settle_displacement_mm": settle_mm,
                "slip_distance_mm": 1e3 * config.slip_distance,
                "unloaded_fingers": unloaded,
                # The object stayed within the slip distance of its planned pose while the grasp was
                # executed, and every planned finger still carries a tenth of its commanded normal
                # force: the disturbance tests then test the planned grasp, not another one the object
                # slid into (held by other links).
                "executed_as_planned": bool(settle_mm <= 1e3 * config.slip_distance and not unloaded),
            }
        )
    return results, trace, layout, disturbance
