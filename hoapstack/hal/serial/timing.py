"""Timing of the host loop and of the link, kept as data.

:class:`LoopStats` records, per tick k with start time t_k,

.. math::

    T_k = t_k - t_{k-1} \\quad (\\text{period}), \\qquad
    E_k = t^{done}_k - t_k \\quad (\\text{execution time}),

and counts an overrun whenever E_k > dt (the tick's work missed its period).
:class:`LinkTiming` keeps each command's round trip r = t_answer - t_sent (the
send of the try that was answered to its STATE) and how late the host watchdog
noticed a dead link. Both keep the last ``capacity`` samples for percentiles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

CAPACITY = 65536  # samples kept: a minute of 1 kHz ticks


@dataclass(frozen=True, slots=True)
class LoopSummary:
    """Loop statistics over the kept samples; times in [us].

    Attributes:
        ticks: ticks recorded in all.
        overruns: ticks whose execution time exceeded the period budget.
        period_p50_us, period_p99_us, period_max_us: tick period T_k.
        exec_p50_us, exec_p99_us, exec_max_us: execution time E_k.
        budget_us: the period budget dt.
    """

    ticks: int
    overruns: int
    period_p50_us: float
    period_p99_us: float
    period_max_us: float
    exec_p50_us: float
    exec_p99_us: float
    exec_max_us: float
    budget_us: float

    def as_dict(self) -> dict[str, float]:
        return {name: getattr(self, name) for name in self.__slots__}


class LoopStats:
    """Period, execution time and overruns of a fixed-rate loop.

    Args:
        dt: the period budget [s].
        capacity: samples kept for percentiles (a ring).
    """

    def __init__(self, dt: float, capacity: int = CAPACITY):
        self.dt = dt
        self.ticks = 0
        self.overruns = 0
        self._period = np.zeros(capacity)
        self._exec = np.zeros(capacity)
        self._last_start: float | None = None

    def record(self, start: float, done: float) -> None:
        """One tick that started at ``start`` and finished its work at ``done`` [s]."""
        i = self.ticks % len(self._exec)
        self._exec[i] = done - start
        self._period[i] = start - self._last_start if self._last_start is not None else np.nan
        self._last_start = start
        self.ticks += 1
        if done - start > self.dt:
            self.overruns += 1

    def summary(self) -> LoopSummary:
        """Percentiles over the kept samples, in [us]."""
        n = min(self.ticks, len(self._exec))
        ex = self._exec[:n] * 1e6
        per = self._period[:n] * 1e6
        per = per[np.isfinite(per)]

        def pct(a: np.ndarray, p: float) -> float:
            return float(np.percentile(a, p)) if a.size else float("nan")

        return LoopSummary(self.ticks, self.overruns, pct(per, 50), pct(per, 99),
                           float(per.max()) if per.size else float("nan"),
                           pct(ex, 50), pct(ex, 99), float(ex.max()) if ex.size else float("nan"),
                           self.dt * 1e6)


class LinkTiming:
    """Round trips of the answered commands and the watchdog's reaction, over the backend's life.

    Attributes:
        count: round trips recorded since the last :meth:`clear`.
        watchdog_late: how long past its deadline the host watchdog noticed the last dead
            link [s]; None while it never tripped.
    """

    def __init__(self, capacity: int = CAPACITY):
        self._samples = np.zeros(capacity)  # ring of r [s], (capacity,)
        self.count = 0
        self.watchdog_late: float | None = None

    def record(self, rtt: float) -> None:
        """One answered command, ``rtt`` [s] after its send."""
        self._samples[self.count % len(self._samples)] = rtt
        self.count += 1

    def samples(self) -> np.ndarray:
        """The kept round trips [s], (min(count, capacity),), a copy."""
        return self._samples[:min(self.count, len(self._samples))].copy()

    def clear(self) -> None:
        """Forget the round trips (to time only what follows, e.g. the active ticks)."""
        self.count = 0
