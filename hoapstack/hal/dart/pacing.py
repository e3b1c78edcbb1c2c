"""Pacing lock-step ticks to the wall clock (``DartConfig.realtime``).

Tick k's deadline is absolute, t_k = t_0 + k dt, so a sleep that overshoots is
absorbed by the next tick; a tick that ends after its deadline is LATE. Only
when the loop falls more than ``slack`` behind does the schedule restart from
now: it never runs fast to catch up on lost time.
"""

from __future__ import annotations

import time


class WallClockPacer:
    """Absolute per-tick deadlines on ``time.perf_counter``.

    Args:
        period: the tick [s].
        slack: how far behind schedule [s] before the schedule restarts from now.
    """

    def __init__(self, period: float, slack: float):
        self.period, self.slack = period, slack
        self.start: float | None = None  # t_0, set by the first wait after restart()
        self.late = False  # the last paced tick ended after its deadline
        self.late_ticks = 0

    def restart(self) -> None:
        """Start a new schedule at the next :meth:`wait`."""
        self.start = None

    def wait(self, tick: int) -> None:
        """Sleep until tick ``tick``'s deadline, or count it late."""
        now = time.perf_counter()
        if self.start is None:
            self.start = now - self.period
        deadline = self.start + tick * self.period
        self.late = now > deadline
        if self.late:
            self.late_ticks += 1
            if now - deadline > self.slack:
                self.start = now - tick * self.period
        else:
            time.sleep(deadline - now)
