"""Disturbances of a rollout as closed-form functions of time, evaluated the same way in NumPy and JAX.

Two kinds, both starting at ``t_start`` (after the grasp has settled), ``tau = max(t - t_start, 0)``:

* an external force on the object (at its centre of mass), ``F(t) = d (F0 + r tau)`` for
  ``t >= t_start``: linear ramp (resisted-force test, ``F0 = 0``) or constant (6-direction test,
  ``r = 0``);
* an acceleration of the hand's mount, ``a(t) = a0 + e A(tau) sin(2 pi f tau)`` with a growing
  amplitude ``A(tau) = min(k tau, A_max)`` (shake test; ``a0`` is a constant part, e.g. ``g`` for
  free fall, which cancels gravity as in the DexGraspBench force test; it acts from
  ``accel_const_start``, by default ``t_start``).

A third, the *load ramp* of grasp execution, acts from ``t = 0`` instead: a force ``L`` on the
object fading linearly to zero over ``lift_time``, ``L (1 - t / lift_time)`` (``L = -m g`` carries the
object's weight at first, so that the fingers close on it before they take the load).

The mount's acceleration enters as the inertial force ``-m_b a(t)`` on every body ``b`` (see
``scene.py``). Every field is per rollout, so one batch mixes directions, axes and grasps.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np


@dataclass(frozen=True)
class Disturbance:
    """Per-rollout disturbance parameters (B rollouts; NumPy float64 arrays).

    Attributes:
        force_dir: ``[B, 3]`` unit direction of the external force on the object.
        force_const: ``[B]`` N, constant part; force_rate: ``[B]`` N/s, ramp rate.
        accel_axis: ``[B, 3]`` unit shake axis of the mount.
        accel_rate: ``[B]`` m/s² per s, growth of the shake amplitude; accel_max: ``[B]`` m/s², its cap.
        accel_freq: ``[B]`` Hz, shake frequency.
        accel_const: ``[B, 3]`` m/s², constant mount acceleration.
        t_start: ``[B]`` s, when the disturbance starts.
        lift_force: ``[B, 3]`` N, load-ramp force on the object at ``t = 0`` (zero: none).
        lift_time: ``[B]`` s, how long it takes to fade to zero.
        accel_const_start: ``[B]`` s, when the constant mount acceleration starts (default
            ``t_start``; 0 for a hand in free fall from the start).
    """

    force_dir: np.ndarray
    force_const: np.ndarray
    force_rate: np.ndarray
    accel_axis: np.ndarray
    accel_rate: np.ndarray
    accel_max: np.ndarray
    accel_freq: np.ndarray
    accel_const: np.ndarray
    t_start: np.ndarray
    lift_force: np.ndarray | None = None
    lift_time: np.ndarray | None = None
    accel_const_start: np.ndarray | None = None

    def __post_init__(self):
        if self.lift_force is None:
            object.__setattr__(self, "lift_force", np.zeros_like(self.force_dir))
        if self.lift_time is None:
            object.__setattr__(self, "lift_time", np.zeros_like(self.force_const))
        if self.accel_const_start is None:
            object.__setattr__(self, "accel_const_start", np.array(self.t_start, copy=True))

    @property
    def batch(self) -> int:
        return int(self.force_dir.shape[0])

    @staticmethod
    def none(batch: int, t_start: float = 0.0) -> Disturbance:
        """No disturbance for ``batch`` rollouts."""
        z3 = np.zeros((batch, 3))
        z = np.zeros(batch)
        return Disturbance(z3, z, z, z3, z, z, z, z3, np.full(batch, float(t_start)))

    @staticmethod
    def concatenate(parts: list[Disturbance]) -> Disturbance:
        return Disturbance(
            **{f.name: np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(Disturbance)}
        )

    def take(self, index: np.ndarray) -> Disturbance:
        return Disturbance(**{f.name: getattr(self, f.name)[index] for f in fields(Disturbance)})

    def as_dict(self) -> dict[str, np.ndarray]:
        return {f.name: getattr(self, f.name) for f in fields(Disturbance)}


def _elapsed(params: dict, time, xp):
    return xp.maximum(time - params["t_start"], 0.0), (time >= params["t_start"])


def object_force(params: dict, time, xp=np):
    """External force ``[B, 3]`` (N) on the object at ``time`` (``[B]`` or scalar, s)."""
    tau, on = _elapsed(params, time, xp)
    magnitude = (params["force_const"] + params["force_rate"] * tau) * on
    lift_time = params["lift_time"]
    fade = xp.clip(1.0 - time / xp.maximum(lift_time, 1e-12), 0.0, 1.0) * (lift_time > 0)
    return params["force_dir"] * magnitude[..., None] + params["lift_force"] * fade[..., None]


def mount_acceleration(params: dict, time, xp=np):
    """Mount acceleration ``[B, 3]`` (m/s², world) at ``time``."""
    tau, on = _elapsed(params, time, xp)
    amplitude = xp.minimum(params["accel_rate"] * tau, params["accel_max"])
    wave = amplitude * xp.sin(2.0 * np.pi * params["accel_freq"] * tau) * on
    const_on = time >= params["accel_const_start"]
    return params["accel_const"] * const_on[..., None] + params["accel_axis"] * wave[..., None]


def applied_wrenches(params: dict, time, body_mass, object_body: int, xp=np):
    """``xfrc_applied [B, nbody, 6]``: inertial forces ``-m_b a(t)`` on all bodies + the object force.

    Args:
        params: ``Disturbance.as_dict()`` (NumPy or JAX arrays).
        time: ``[B]`` s.
        body_mass: ``[nbody]`` kg.
        object_body: body id of the object.
    """
    accel = mount_acceleration(params, time, xp)  # [B, 3]
    force = -body_mass[None, :, None] * accel[:, None, :]  # [B, nbody, 3]
    extra = object_force(params, time, xp)  # [B, 3]
    onehot = (xp.arange(body_mass.shape[0]) == object_body).astype(force.dtype)
    force = force + onehot[None, :, None] * extra[:, None, :]
    return xp.concatenate([force, xp.zeros_like(force)], axis=-1)
