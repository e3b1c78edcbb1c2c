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
"""

from __future__ import annotations

from dataclasses import dataclass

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

    @property
    def tripped(self) -> bool:
        return self.reason is not None

    def reset(self) -> None:
        self.reason, self.trip_time = None, None
        self._margin_ticks = self._com_ticks = self._force_ticks = 0

    def trip(self, t: float, reason: str) -> None:
        """Trip now (first reason wins)."""
        if self.reason is None:
            self.reason, self.trip_time = reason, t

    def check(self, t: float, health: Health, force_total: float, zmp_margin: float,
              com_error: float) -> bool:
        """Update with this tick's figures; returns True when tripped (now or before)."""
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
        return self.reason is not None
