"""How much the sole force jumps when the robot node hands over from one law to the next.

A hand-over (ramp -> controller, tracking -> stale hold, hold -> resumed commands,
tracking -> stop) must be bumpless: the total sole force, which a jump in the servo
targets or the CoM reference shows at once, may change by a few percent of the weight
between two ticks. :class:`ForceSteps` keeps the largest change in the ticks after each
hand-over, by name, for the summary (``handover_max_force_step_n``).

The force is taken through a running median of :data:`MEDIAN` ticks first: DART's
contacts spike the force of a moving robot by 2-6 N for single ticks whatever the
commands, and a median removes a one- or two-tick spike while a jump in the targets,
which lasts, passes through whole (the old start's 27 N dip shows as 27 N).
"""

from __future__ import annotations

import math
import statistics
from collections import deque

from hoapstack.hal.types import SensorFrame

WINDOW = 20
"""Ticks after a hand-over that count for it. A jump in the targets or the reference shows
within a few ticks; later, the moving robot's contacts alone spike the force by 2-6 N in
single ticks whatever the commands (DART, no-ball task: 0.0 N in the 150 ticks after a
stale hold and after its resume, then such spikes 170 ticks on), which a longer window
would blame on the hand-over."""


MEDIAN = 5
"""Ticks of the running median the force steps are taken on."""


class ForceSteps:
    """The largest tick-to-tick change of the total sole force [N] after each hand-over.

    Args:
        window: ticks after a hand-over that count for it.
    """

    def __init__(self, window: int = WINDOW):
        self.window = window
        self.worst: dict[str, float] = {}
        self.counts: dict[str, int] = {}
        self._open: dict[str, int] = {}  # hand-over name -> ticks left in its window
        self._last: float | None = None
        self._recent: deque[float] = deque(maxlen=MEDIAN)

    def mark(self, name: str) -> None:
        """A hand-over named ``name`` happens at the next tick (the step into it counts)."""
        self._open[name] = self.window
        self.counts[name] = self.counts.get(name, 0) + 1
        self.worst.setdefault(name, 0.0)

    def see(self, frame: SensorFrame) -> None:
        """This tick's frame (call once per tick, in order)."""
        raw = float(frame.sole_forces.sum())
        if not math.isfinite(raw):
            return
        self._recent.append(raw)
        total = statistics.median(self._recent)
        if self._last is not None:
            step = abs(total - self._last)
            for name in list(self._open):
                self.worst[name] = max(self.worst[name], step)
                self._open[name] -= 1
                if self._open[name] <= 0:
                    del self._open[name]
        self._last = total

    def forget(self) -> None:
        """The next frame follows a gap (e.g. a deactivate): do not difference across it."""
        self._last = None
        self._recent.clear()
        self._open.clear()

    def summary(self) -> dict[str, float]:
        """Hand-over name -> the largest force step seen after it [N]."""
        return {k: round(v, 4) for k, v in self.worst.items()}
