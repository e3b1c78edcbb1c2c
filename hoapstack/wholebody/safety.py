"""The controller's safety monitor: trip to a safe hold and say why.

Checks, each tick, in this order: the backend's health bits (ESTOP, FAULT),
ground contact (total sole force below a fraction of the weight: the feet
are leaving the ground), the ZMP margin to the support polygon edge,
and the CoM error. Contact and CoM error must stay past their threshold for ``persistence``
consecutive ticks (single-sample force spikes at contact changes should not
trip it), the ZMP margin for ``margin_persistence`` ticks: the ZMP sits on the
sole edge for the whole of a survivable 1 N s, 0.1 s push at the torso (its
moment alone shifts the ZMP by F h / (m g) = 4 cm), so only a tipping that
lasts longer than such a push counts. A trip latches until :meth:`reset`.

Chatter: a servo loop past its stability bound (an explicit PD with
``k_d > 2 I / dt``) oscillates at hundreds of Hz without falling, so neither
the fall detector nor the checks above see it. :class:`ChatterMeter` measures
the joints' high-frequency velocity: the three-tap high-pass

.. math::

    h_k = \\dot q_{k-1} - (\\dot q_{k-2} + \\dot q_k) / 2

(zero for constant and linearly changing rates; gain ``1 - cos(2 pi f dt)``:
0.002 at 10 Hz, 1 at 250 Hz, 2 at 500 Hz) and its mean square per joint over
``tau`` (an exponential mean, ``m += (dt / tau)(h^2 - m)``); the chatter is the
root of the largest. The whole-body punch on the reference servo (its impact
included) peaks at 0.24 rad/s, stance and a 1 N s push stay below 0.02; an
explicit PD at a 1 ms step (k_d = 5 > 4) chatters at 3.5 rad/s. The monitor
trips past ``chatter_max`` for ``persistence`` ticks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from hoapstack.hal.types import Health

_STOP = int(Health.ESTOP | Health.FAULT)


@dataclass(frozen=True, slots=True)
class SafetyLimits:
    """Thresholds of the monitor."""

    zmp_margin_min: float = 0.001     # [m] ZMP closer than this to the edge ...
    margin_persistence: int = 200     # ... for this many consecutive ticks
    com_error_max: float = 0.03       # [m] CoM farther than this from its reference ...
    min_force_fraction: float = 0.3   # (or total sole force below this fraction of m g)
    persistence: int = 10             # ... for this many consecutive ticks
    chatter_max: float = 1.0          # [rad/s] high-frequency joint velocity (ChatterMeter)
    chatter_tau: float = 0.05         # [s] its averaging time


@njit(cache=True)
def chatter_step(prev2: np.ndarray, prev1: np.ndarray, dq: np.ndarray, mean_square: np.ndarray,
                 rate: float) -> float:
    """h = q'_{k-1} - (q'_{k-2} + q'_k) / 2, m += rate (h^2 - m) per joint, then the rates
    shift (prev2 <- prev1 <- dq); returns max m (one compiled call per tick)."""
    worst = 0.0
    for j in range(dq.shape[0]):
        h = prev1[j] - 0.5 * (prev2[j] + dq[j])
        mean_square[j] += rate * (h * h - mean_square[j])
        worst = max(worst, mean_square[j])
        prev2[j] = prev1[j]
        prev1[j] = dq[j]
    return worst


class ChatterMeter:
    """High-frequency joint velocity [rad/s] (module docstring), updated once per tick.

    Args:
        n: joints.
        dt: the tick [s].
        tau: the averaging time [s].
    """

    def __init__(self, n: int, dt: float, tau: float):
        self.rate = dt / tau
        self._prev2, self._prev1 = np.zeros(n), np.zeros(n)
        self._mean_square = np.zeros(n)
        self._seen = 0
        self.value = 0.0  # this tick's chatter [rad/s]
        self.peak = 0.0  # the largest since construction [rad/s]

    def update(self, dq: np.ndarray) -> float:
        """Take this tick's joint rates; returns the chatter (0 until three ticks were seen)."""
        return self.record(chatter_step(self._prev2, self._prev1, dq, self._mean_square,
                                        self.step_rate))

    @property
    def step_rate(self) -> float:
        """The averaging rate dt / tau of this tick's step (0 until two ticks were seen)."""
        return self.rate if self._seen >= 2 else 0.0

    @property
    def buffers(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q'_{k-2}, q'_{k-1} and the mean squares, as :func:`chatter_step` takes them."""
        return self._prev2, self._prev1, self._mean_square

    def record(self, worst: float) -> float:
        """The tick's :func:`chatter_step` result (the largest mean square) taken: returns
        the chatter [rad/s]."""
        self._seen += 1
        self.value = math.sqrt(worst)
        self.peak = max(self.peak, self.value)
        return self.value


def warm_up() -> None:
    """Compile (or load from numba's cache) :func:`chatter_step` before a controller's loop."""
    dq = np.zeros(3)
    chatter_step(np.zeros(3), np.zeros(3), dq, np.zeros(3), 0.0)
    dq.setflags(write=False)  # a sensor frame's arrays are read-only (another numba type)
    chatter_step(np.zeros(3), np.zeros(3), dq, np.zeros(3), 0.0)


class SafetyMonitor:
    """Latches the first reason to stop.

    Args:
        limits: thresholds.
        weight: the robot's weight m g [N].
    """

    def __init__(self, limits: SafetyLimits, weight: float):
        self.limits, self.weight = limits, weight
        self.reason: str | None = None
        self.trip_time: float | None = None
        self._margin_ticks = 0
        self._com_ticks = 0
        self._force_ticks = 0
        self._chatter_ticks = 0

    @property
    def tripped(self) -> bool:
        return self.reason is not None

    def reset(self) -> None:
        self.reason, self.trip_time = None, None
        self._margin_ticks = self._com_ticks = self._force_ticks = self._chatter_ticks = 0

    def trip(self, t: float, reason: str) -> None:
        """Trip now (first reason wins)."""
        if self.reason is None:
            self.reason, self.trip_time = reason, t

    def check(self, t: float, health: Health, force_total: float, zmp_margin: float,
              com_error: float, chatter: float = 0.0) -> bool:
        """Update with this tick's figures (chatter: :class:`ChatterMeter` [rad/s]); returns
        True when tripped (now or before)."""
        if self.reason is not None:
            return True
        L = self.limits
        bad = int(health) & _STOP  # the stop bits that are set
        if bad:
            self.trip(t, f"backend health {Health(bad)!r}")
            return True
        low = force_total < L.min_force_fraction * self.weight
        self._force_ticks = self._force_ticks + 1 if low else 0
        if self._force_ticks >= L.persistence:
            self.trip(t, f"sole force {force_total:.1f} N < {L.min_force_fraction:.0%} of weight: "
                         "feet leaving the ground")
        elif not low:
            self._margin_ticks = self._margin_ticks + 1 if zmp_margin < L.zmp_margin_min else 0
            self._com_ticks = self._com_ticks + 1 if com_error > L.com_error_max else 0
            if self._margin_ticks >= L.margin_persistence:
                self.trip(t, f"ZMP margin {zmp_margin * 1000:.1f} mm < "
                             f"{L.zmp_margin_min * 1000:.1f} mm")
            elif self._com_ticks >= L.persistence:
                self.trip(t, f"CoM error {com_error * 1000:.1f} mm > "
                             f"{L.com_error_max * 1000:.1f} mm")
        self._chatter_ticks = self._chatter_ticks + 1 if chatter > L.chatter_max else 0
        if self._chatter_ticks >= L.persistence:
            self.trip(t, f"joint chatter {chatter:.2f} rad/s > {L.chatter_max:.2f} rad/s "
                         "of high-frequency joint velocity (servo loop unstable?)")
        return self.reason is not None
