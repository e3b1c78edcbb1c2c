"""Safety clamps applied by every backend before a command reaches the servos.

Controllers never clamp; the HAL does, and counts every clamp so that nothing
is clipped silently. Per joint i and tick of length dt:

.. math::

    q^{cmd}_i = \\mathrm{clip}\\big(\\mathrm{clip}(q^{target}_i, q^{prev}_i - \\Delta_i,
                 q^{prev}_i + \\Delta_i),\\; q^{lo}_i, q^{hi}_i\\big),
    \\qquad \\Delta_i = \\min(\\Delta_{max}, \\dot q^{max}_i\\, dt)

and the feed-forward velocity is clipped to [-qdot_max, qdot_max].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from hoapstack.constants import TICK
from hoapstack.hal.exceptions import CommandError, HalError
from hoapstack.hal.types import JointCommand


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
        self.counts = ClampCounts(np.zeros(n, int), np.zeros(n, int), np.zeros(n, int))
        self._delta = np.minimum(self.max_step, self.velocity_limit * self.dt)
        self._shape = (n,)

    def reset(self, q_measured: ArrayLike) -> None:
        """Start from the measured posture (on activate): the first step is measured from it."""
        self._previous = np.clip(np.asarray(q_measured, dtype=float), self.lower, self.upper)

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
        """Validate, clamp and count; returns the command actually sent.

        Each clip is written ``np.minimum(np.maximum(x, lo), hi)``: the values of
        ``np.clip(x, lo, hi)`` with less call overhead on the 1 kHz path
        (``write_clamps`` in ``hoapstack bench sim``).
        """
        target = self._checked(command.q_target, "q_target")
        raw = None if command.dq_ff is None else self._checked(command.dq_ff, "dq_ff")
        if self._previous is None:
            raise HalError("SafetyClamp.apply before reset (activate resets it)")
        prev, delta, counts = self._previous, self._delta, self.counts
        stepped = np.minimum(np.maximum(target, prev - delta), prev + delta)
        counts.step += stepped != target
        q = np.minimum(np.maximum(stepped, self.lower), self.upper)
        counts.position += q != stepped
        dq = None
        if raw is not None:
            dq = np.minimum(np.maximum(raw, -self.velocity_limit), self.velocity_limit)
            counts.velocity += dq != raw
            dq.setflags(write=False)
        self._previous = q
        q.setflags(write=False)
        return JointCommand(q, dq)

    def _checked(self, value: ArrayLike, name: str) -> np.ndarray:
        """``value`` as a float array, validated (:meth:`validate`'s errors).

        Fast path for a float64 array of the right length: x . x is finite only if every
        element is (one BLAS call); anything else goes through the full check.
        """
        if (type(value) is np.ndarray and value.dtype == np.float64
                and value.shape == self._shape and math.isfinite(value.dot(value))):
            return value
        self._validate_field(name, value)
        return np.asarray(value, dtype=float)
