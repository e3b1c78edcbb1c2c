"""The decision clock: which ticks of the task clock a policy decides at.

A task decides every ``decision_dt`` [s] from ``t_start`` until ``t_end`` (task clock, 0 at
the start of the task). In ticks k (``TICK`` = 1 ms each; the task's times are whole
ticks), with f = round(t_start / TICK), n = round(decision_dt / TICK) and
e = round(t_end / TICK):

.. math::

    \\text{window: } f \\le k < e, \\qquad \\text{decision: } f \\le k < e,\\;
    (k - f) \\bmod n = 0.

The robot node's tasks (the ball punch, the no-ball task) time their decisions, the state
they publish at each and the end of the decisions by this one clock.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from hoapstack.constants import TICK


@dataclass(frozen=True, slots=True)
class DecisionClock:
    """Decision ticks ``first``, ``first + every``, ... before ``end`` (module docstring)."""

    first: int
    every: int
    end: int

    @classmethod
    def of(cls, task: Mapping[str, float] | object) -> DecisionClock:
        """The clock of a task: a :class:`~hoapstack.learning.task.TaskConfig` or its dict
        (``t_start``, ``decision_dt``, ``t_end`` [s])."""
        def ticks(name: str) -> int:
            seconds = task[name] if isinstance(task, Mapping) else getattr(task, name)
            return round(float(seconds) / TICK)

        return cls(ticks("t_start"), ticks("decision_dt"), ticks("t_end"))

    def in_window(self, k: int) -> bool:
        """Whether task tick ``k`` is in the decision window [t_start, t_end)."""
        return self.first <= k < self.end

    def is_decision(self, k: int) -> bool:
        """Whether a decision is taken at task tick ``k``."""
        return self.first <= k < self.end and (k - self.first) % self.every == 0
