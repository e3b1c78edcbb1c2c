"""Minimum-jerk ramps of the servo targets, and the targets in force when a sequence starts.

A ramp takes the joint targets from ``q_from`` to ``q_to`` over ``duration`` T [s] along

.. math::

    q(t) = q_0 + (q_1 - q_0)\\,s(t/T),\\qquad s(u) = 10u^3 - 15u^4 + 6u^5,

which starts and ends with zero velocity and acceleration, so the servo targets
neither step nor kink at either end; its peak speed is 1.875 |q_1 - q_0| / T at
u = 1/2. A ramp whose peak speed passes ``max_speed`` is refused with the joint and
the shortest duration that would do (a real robot must not be yanked into its stance).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hoapstack.exceptions import HoapError
from hoapstack.hal.backend import Backend
from hoapstack.hal.capabilities import StartPosture
from hoapstack.model import Hoap2Model

MIN_JERK_PEAK = 1.875  # max of s'(u) over [0, 1]


class SequenceError(HoapError):
    """A start-up or stop sequence that cannot run as asked (the message says why)."""


def min_jerk(u: float) -> tuple[float, float, float]:
    """s(u), s'(u), s''(u) of the minimum-jerk profile, u clipped to [0, 1] (derivatives in u)."""
    u = min(1.0, max(0.0, u))
    u2 = u * u
    s = u2 * u * (10.0 - 15.0 * u + 6.0 * u2)
    ds = 30.0 * u2 * (1.0 - 2.0 * u + u2)
    dds = 60.0 * u * (1.0 - 3.0 * u + 2.0 * u2)
    return s, ds, dds


def min_jerk_decay_integral(u: float) -> float:
    """I(u) = int_0^u (1 - s(w)) dw, u clipped to [0, 1]; I(1) = 1/2.

    The distance covered while a velocity v decays as v (1 - s(t/T)) is v T I(t/T).
    """
    u = min(1.0, max(0.0, u))
    u4 = u ** 4
    return u - 2.5 * u4 + 3.0 * u4 * u - u4 * u * u


@dataclass(frozen=True, slots=True)
class Ramp:
    """Targets from ``q_from`` to ``q_to`` [rad], (21,) each, over ``duration`` [s] (min-jerk)."""

    q_from: np.ndarray
    q_to: np.ndarray
    duration: float

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Targets [rad] and their velocity [rad/s], (21,) each, ``t`` [s] after the start."""
        s, ds, _ = min_jerk(t / self.duration)
        delta = self.q_to - self.q_from
        return self.q_from + s * delta, (ds / self.duration) * delta

    def peak_speed(self) -> np.ndarray:
        """Each joint's largest target speed on the ramp [rad/s], (21,)."""
        return MIN_JERK_PEAK * np.abs(self.q_to - self.q_from) / self.duration


def make_ramp(model: Hoap2Model, q_from: np.ndarray, q_to: np.ndarray, duration: float,
              max_speed: float) -> Ramp:
    """A checked :class:`Ramp`: finite postures inside the joint limits, speeds within bounds.

    Args:
        model: names and joint limits.
        q_from, q_to: start and end targets [rad], (21,) each.
        duration: [s], > 0.
        max_speed: the largest target speed allowed on the ramp [rad/s].

    Raises:
        SequenceError: naming the posture, joint or duration at fault.
    """
    n = len(model.joint_names)
    a, b = (np.array(q, dtype=float) for q in (q_from, q_to))
    for name, q in (("start", a), ("target", b)):
        if q.shape != (n,) or not np.isfinite(q).all():
            raise SequenceError(f"ramp {name} posture must be {n} finite angles, got {q.shape}")
    outside = (b < model.lower) | (b > model.upper)
    if outside.any():
        j = int(np.argmax(outside))
        raise SequenceError(f"ramp target {model.joint_names[j]} = {b[j]:.3f} rad is outside "
                            f"its limits [{model.lower[j]:.3f}, {model.upper[j]:.3f}]")
    if not (duration > 0 and np.isfinite(duration)):
        raise SequenceError(f"ramp duration must be a positive number of seconds, got {duration}")
    ramp = Ramp(a, b, float(duration))
    speed = ramp.peak_speed()
    if speed.max() > max_speed:
        j = int(np.argmax(speed))
        need = MIN_JERK_PEAK * abs(b[j] - a[j]) / max_speed
        raise SequenceError(f"ramp moves {model.joint_names[j]} by {b[j] - a[j]:+.3f} rad in "
                            f"{duration:g} s ({speed[j]:.2f} rad/s > {max_speed:g}); "
                            f"ramp for at least {need:.1f} s")
    return ramp


def targets_in_force(backend: Backend) -> np.ndarray:
    """The joint targets the servos hold before anything was written [rad], (21,).

    A simulated robot's servos hold the posture it was built in (:class:`StartPosture`);
    its ``hold_command()`` after activation is the *measured* posture (the HAL's clamps
    start there), which is the sagged one. Any other backend: ``hold_command()``.
    """
    if isinstance(backend, StartPosture):
        return np.array(backend.start_posture(), dtype=float)
    return np.array(backend.hold_command().q_target, dtype=float)
