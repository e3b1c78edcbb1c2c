"""Safety clamps applied by every backend before a command reaches the servos.

Controllers never clamp; the HAL does, and counts every clamp so that nothing
is clipped silently. Per joint i and tick of length dt:

.. math::

    q^{cmd}_i = \\mathrm{clip}\\big(\\mathrm{clip}(q^{target}_i, q^{prev}_i - \\Delta_i,
                 q^{prev}_i + \\Delta_i),\\; q^{lo}_i, q^{hi}_i\\big),
    \\qquad \\Delta_i = \\min(\\Delta_{max}, \\dot q^{max}_i\\, dt)

and the feed-forward velocity is clipped to [-qdot_max, qdot_max]. Both clips run
compiled (:func:`clamp_targets` and :func:`clamp_rates` through numba, one call each on the
1 kHz path): :func:`kernels` compiles them, or loads them from numba's cache, when the first
clamp is made, not when this module is imported (every command line's parser imports it,
and numba takes about half a second to load).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from hoapstack.constants import TICK
from hoapstack.hal.exceptions import CommandError, HalError
from hoapstack.hal.types import JointCommand


def clamp_targets(target: np.ndarray, previous: np.ndarray, delta: np.ndarray,
                  lower: np.ndarray, upper: np.ndarray, step_counts: np.ndarray,
                  position_counts: np.ndarray) -> np.ndarray:
    """q_i = clip(clip(target_i, prev_i - Delta_i, prev_i + Delta_i), lo_i, hi_i) (the
    module docstring), a new array; counts each joint whose step or position clip acted."""
    q = np.empty_like(target)
    for i in range(len(target)):
        stepped = min(max(target[i], previous[i] - delta[i]), previous[i] + delta[i])
        q[i] = min(max(stepped, lower[i]), upper[i])
        step_counts[i] += stepped != target[i]
        position_counts[i] += q[i] != stepped
    return q


def clamp_rates(raw: np.ndarray, limit: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """dq_i = clip(raw_i, -qdot_max_i, qdot_max_i), a new array; counts each clip."""
    dq = np.empty_like(raw)
    for i in range(len(raw)):
        dq[i] = min(max(raw[i], -limit[i]), limit[i])
        counts[i] += dq[i] != raw[i]
    return dq


@functools.cache
def kernels() -> tuple[Callable[..., np.ndarray], Callable[..., np.ndarray]]:
    """:func:`clamp_targets` and :func:`clamp_rates` compiled (or loaded from numba's cache)
    for commands in writable and in read-only arrays (numba types them apart; the previous
    target is always read-only), once per process."""
    from numba import njit

    targets, rates = njit(cache=True)(clamp_targets), njit(cache=True)(clamp_rates)
    counts, previous = np.zeros(2, dtype=np.int64), np.zeros(2)
    previous.setflags(write=False)
    for writable in (True, False):
        x = np.zeros(2)
        x.setflags(write=writable)
        targets(x, previous, np.zeros(2), np.zeros(2), np.zeros(2), counts, counts)
        rates(x, np.zeros(2), counts)
    return targets, rates


@dataclass
class ClampCounts:
    """How often each clamp acted, per joint (arrays of ints, model order)."""

    position: np.ndarray
    step: np.ndarray
    velocity: np.ndarray

    @property
    def total(self) -> int:
        return int(self.position.sum() + self.step.sum() + self.velocity.sum())

    def as_dict(self, names: tuple[str, ...]) -> dict[str, dict[str, int]]:
        """Non-zero counts by kind and joint name."""
        out: dict[str, dict[str, int]] = {}
        for kind in ("position", "step", "velocity"):
            counts = getattr(self, kind)
            out[kind] = {names[i]: int(c) for i, c in enumerate(counts) if c}
        return out


@dataclass
class SafetyClamp:
    """Position, per-tick change and velocity clamps.

    Args:
        names: joint names (model order), for error messages.
        lower, upper: position limits [rad].
        velocity_limit: maximum joint speed [rad/s].
        dt: command period [s].
        max_step: cap on the change of target per tick [rad].
    """

    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    velocity_limit: np.ndarray
    dt: float = TICK
    max_step: float = 0.01
    counts: ClampCounts = field(init=False)
    _previous: np.ndarray | None = field(init=False, default=None)

    def __post_init__(self) -> None:
        n = len(self.names)
        self.counts = ClampCounts(*(np.zeros(n, dtype=np.int64) for _ in range(3)))
        self.lower, self.upper, self.velocity_limit = (  # own writable copies: one kernel type
            np.array(a, dtype=float) for a in (self.lower, self.upper, self.velocity_limit))
        self._delta = np.minimum(self.max_step, self.velocity_limit * self.dt)
        self._shape = (n,)
        self._clip_targets, self._clip_rates = kernels()

    def reset(self, q_measured: ArrayLike) -> None:
        """Start from the measured posture (on activate): the first step is measured from it."""
        self._previous = np.clip(np.asarray(q_measured, dtype=float), self.lower, self.upper)
        self._previous.setflags(write=False)

    @property
    def previous(self) -> np.ndarray | None:
        """The last command that was applied (read-only view), or None before reset."""
        return self._previous

    def validate(self, command: JointCommand) -> None:
        """Raise :class:`CommandError` for a wrong shape or a non-finite value."""
        for name, value in (("q_target", command.q_target), ("dq_ff", command.dq_ff)):
            if value is not None:
                self._validate_field(name, value)

    def _validate_field(self, name: str, value: ArrayLike) -> None:
        n = len(self.names)
        arr = np.asarray(value)
        if arr.shape != (n,):
            raise CommandError(f"{name} must have {n} values, got shape {arr.shape}", name)
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            joint = self.names[bad[0]]
            raise CommandError(f"{name} is not finite at joint {joint!r}", name, joint)

    def apply(self, command: JointCommand) -> JointCommand:
        """Validate, clamp and count (:func:`clamp_targets`, :func:`clamp_rates`, compiled);
        returns the command actually sent."""
        target = self._checked(command.q_target, "q_target")
        raw = None if command.dq_ff is None else self._checked(command.dq_ff, "dq_ff")
        if self._previous is None:
            raise HalError("SafetyClamp.apply before reset (activate resets it)")
        counts = self.counts
        q = self._clip_targets(target, self._previous, self._delta, self.lower, self.upper,
                               counts.step, counts.position)
        dq = None
        if raw is not None:
            dq = self._clip_rates(raw, self.velocity_limit, counts.velocity)
            dq.setflags(write=False)
        self._previous = q
        q.setflags(write=False)
        return JointCommand(q, dq)

    def _checked(self, value: ArrayLike, name: str) -> np.ndarray:
        """``value`` as a float array, validated (:meth:`validate`'s errors).

        Fast path for a contiguous float64 array of the right length: x . x is finite only
        if every element is (one BLAS call); anything else goes through the full check and
        comes back as a contiguous float64 array (the kernels' one layout).
        """
        if (type(value) is np.ndarray and value.dtype == np.float64
                and value.shape == self._shape and value.flags.c_contiguous
                and math.isfinite(value.dot(value))):
            return value
        self._validate_field(name, value)
        return np.ascontiguousarray(value, dtype=float)
