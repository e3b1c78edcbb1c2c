"""The learned task's scenario, run tick by tick under a node's control.

The scenario is :class:`hoapstack.learning.task.PunchEnv`'s, not a copy: settle and hold
until ``t_start``, CoM velocity commands every 50 ms until ``t_end``, the ball's momentum
and the fall criteria as ``hoapstack eval`` computes them. :class:`DeployedPunch` plugs
the robot node into PunchEnv's public hooks (``before_start``, ``before_tick``,
``after_tick``, and ``episode_hooks``: the tick loop's hooks), so the node can ramp to the
stance before the controller takes over, publish state, follow the newest command, fall
back to a hold and stop between any two ticks (``PunchEnv.step`` runs 50 ticks at once).
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from hoapstack.constants import TICK
from hoapstack.hal.backend import Backend
from hoapstack.learning.task import PunchEnv, env_options
from hoapstack.runtime.decisions import DecisionClock
from hoapstack.runtime.loop import Hook, TickLoop
from hoapstack.wholebody.controller import Controller
from hoapstack.wholebody.references import ComReference


class TickHook(Protocol):
    """What the robot node does around each 1 ms tick of the scenario."""

    def episode_hooks(self, env: DeployedPunch) -> list[Hook]:
        """The episode's tick-loop hooks, once its backend and controller exist."""

    def before_start(self, env: DeployedPunch) -> np.ndarray | None:
        """Before the controller's first tick: the targets in force [rad] (or None)."""

    def before_tick(self, env: DeployedPunch, ref: ComReference | None) -> ComReference | None:
        """The reference to use this tick (``ref`` is the scenario's); may raise StopLoop."""

    def after_tick(self, env: DeployedPunch) -> None:
        """Called after each tick (publish state, count)."""


class DeployedPunch(PunchEnv):
    """:class:`PunchEnv` whose start and every tick go through a :class:`TickHook`.

    Args:
        hook: the robot node.
        task_dict: the learned file's task (``Learned.task``).
        backend: a registered backend name that can hold a ball.
        backend_options: its config fields (e.g. ``realtime=True``).
    """

    def __init__(self, hook: TickHook, task_dict: dict, backend: str = "dart",
                 backend_options: dict | None = None):
        super().__init__(**env_options(task_dict, "nominal", backend_options), backend=backend)
        self.hook = hook
        self.decisions = DecisionClock.of(self.task)  # the ticks the policy decides at

    # PunchEnv's public hooks
    def episode_hooks(self) -> list[Hook]:
        return self.hook.episode_hooks(self)

    def before_start(self) -> np.ndarray | None:
        return self.hook.before_start(self)

    def before_tick(self, ref: ComReference | None) -> ComReference | None:
        return self.hook.before_tick(self, ref)

    def after_tick(self) -> None:
        self.hook.after_tick(self)

    def plain_tick(self, ref: ComReference | None) -> None:
        """One tick without the node's hooks and the loop's ``before_tick`` (the controlled
        stop after StopLoop: a stop is not interrupted); the loop's ``after_tick`` runs."""
        self._tick_task(ref)

    # -- read-only views for the node ---------------------------------------------
    @property
    def t(self) -> float:
        """Task time [s] of the next tick, ``ticks * TICK`` (the policy's observation time)."""
        return self.ticks * TICK

    @property
    def robot(self) -> Backend:
        if self.backend is None:
            raise RuntimeError("no backend before reset")
        return self.backend

    @property
    def tick_loop(self) -> TickLoop:
        if self.loop is None:
            raise RuntimeError("no tick loop before reset")
        return self.loop

    @property
    def ctrl(self) -> Controller:
        return self.controller

    @property
    def started(self) -> bool:
        """Whether the controller has taken over."""
        return getattr(self, "controller", None) is not None and self.controller.start is not None

    def hold_here(self) -> ComReference:
        """Hold the CoM where the controller estimates it now."""
        return ComReference.hold(np.array(self.controller.state.com[:2]))

    def in_decisions(self) -> bool:
        """Whether the next tick is in the decision window [t_start, t_end)."""
        return self.decisions.in_window(self.ticks)

    def result(self) -> dict[str, Any]:
        """Momentum [kg m/s] and fall of the run so far, as ``PunchEnv`` reports them."""
        info = self.final_info()
        return {"ball_momentum": info["momentum"], "fell": info["fell"],
                "end_reason": info["end_reason"]}
