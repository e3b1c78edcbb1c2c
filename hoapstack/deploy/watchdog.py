"""Staleness watchdog of the command stream: a pure class, time is passed in.

The robot feeds it the receipt time of each valid command and asks, every tick, whether
the newest command is still fresh. A stale stream means the policy (or the link) is gone:
the robot must stop following commands. Pure so that it is tested in simulated time and
runs the same on the robot's clock.
"""

from __future__ import annotations

import math


class StalenessWatchdog:
    """Says whether the last command is fresh, and counts fresh -> stale transitions.

    Before the first command the stream is stale (nothing to follow), and that initial
    state is not counted as a stale event: only losing a stream that was fresh is.

    Args:
        timeout: age [s] past which the last command is stale (100 ms by default).
    """

    def __init__(self, timeout: float = 0.1):
        if not (timeout > 0 and math.isfinite(timeout)):
            raise ValueError(f"timeout must be a positive number of seconds, got {timeout!r}")
        self.timeout = timeout
        self.last: float | None = None
        """Receipt time of the newest command [s], None before the first."""
        self.stale_events = 0
        """Times the stream went from fresh to stale."""
        self._fresh = False

    def feed(self, t: float) -> None:
        """Record a command received at time ``t`` [s]. An older time than the last is ignored."""
        if self.last is None or t > self.last:
            self.last = t

    def age(self, now: float) -> float:
        """Seconds since the newest command (infinity before the first)."""
        return math.inf if self.last is None else now - self.last

    def check(self, now: float) -> bool:
        """True if the newest command is fresh at ``now`` [s]; counts a transition to stale.

        Call it once per control tick; a command exactly ``timeout`` old is still fresh.
        """
        fresh = self.age(now) <= self.timeout
        if self._fresh and not fresh:
            self.stale_events += 1
        self._fresh = fresh
        return fresh

    @property
    def fresh(self) -> bool:
        """The result of the last :meth:`check`."""
        return self._fresh
