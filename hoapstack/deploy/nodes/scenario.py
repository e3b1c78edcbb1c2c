"""The learned task's scenario, run tick by tick under a node's control.

The scenario is :class:`hoapstack.learning.task.PunchEnv`'s, not a copy: settle and hold
until ``t_start``, CoM velocity commands every 50 ms until ``t_end``, the ball's momentum
and the fall criteria as ``hoapstack eval`` computes them. :class:`DeployedPunch` only adds
a per-tick hook, so the robot node can publish state, follow the newest command, fall back
to a hold and stop between any two ticks (``PunchEnv.step`` runs 50 ticks at once).

Seam: ``PunchEnv`` builds the controller right after ``activate`` (a simple start). The
start-up ramp and bumpless hand-over (``hoapstack.runtime.sequence``) will plug in at
:meth:`DeployedPunch.reset`; nothing else here depends on how the controller started.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from hoapstack.constants import TICK
from hoapstack.hal.backend import Backend
from hoapstack.learning.task import PunchEnv, env_options
from hoapstack.wholebody.controller import Controller
from hoapstack.wholebody.references import ComReference


class StopRun(Exception):
    """Raised by a tick hook to leave the scenario before the next tick (estop, signal).

    Attributes:
        reason: "estop" or "signal" (what the summary reports).
    """

    def __init__(self, reason: str):
        self.reason = reason
        super().__init__(reason)


class TickHook(Protocol):
    """What the robot node does around each 1 ms tick of the scenario."""

    def before_tick(self, env: DeployedPunch, ref: ComReference | None) -> ComReference | None:
        """The reference to use this tick (``ref`` is the scenario's); may raise StopRun."""

    def after_tick(self, env: DeployedPunch) -> None:
        """Called after each tick (publish state, count)."""


class DeployedPunch(PunchEnv):
    """:class:`PunchEnv` whose every tick goes through a :class:`TickHook`.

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

    # PunchEnv keeps its tick private; this is the one place deploy reaches into it.
    def _tick(self, ref: ComReference | None) -> float:
        ref = self.hook.before_tick(self, ref)
        reward = super()._tick(ref)
        self.hook.after_tick(self)
        return reward

    def hold_tick(self, ref: ComReference) -> None:
        """One tick through the hook (the hold after the task)."""
        self._tick(ref)

    def plain_tick(self, ref: ComReference | None) -> None:
        """One tick without the hook (the controlled stop after StopRun)."""
        super()._tick(ref)

    # -- read-only views for the node ---------------------------------------------
    @property
    def tick(self) -> int:
        """Ticks since the reset (the observation's time is ``tick * TICK``)."""
        return int(self._k)

    @property
    def t(self) -> float:
        """Task time [s] of the next tick, ``tick * TICK`` (the policy's observation time)."""
        return self._k * TICK

    @property
    def robot(self) -> Backend:
        if self.backend is None:
            raise RuntimeError("no backend before reset")
        return self.backend

    @property
    def ctrl(self) -> Controller:
        return self.controller

    @property
    def ended(self) -> str | None:
        """Why the episode terminated (a fall), or None."""
        return self._ended

    def hold_here(self) -> ComReference:
        """Hold the CoM where the controller estimates it now."""
        return ComReference.hold(np.array(self.controller.state.com[:2]))

    def in_decisions(self) -> bool:
        """Whether the next tick is in the decision window [t_start, t_end)."""
        T = self.task
        return T.t_start - 1e-9 <= self.t < T.t_end - 1e-9

    def result(self) -> dict[str, Any]:
        """Momentum [kg m/s] and fall of the run so far, as ``PunchEnv`` reports them."""
        info = self._final_info()
        return {"ball_momentum": info["momentum"], "fell": info["fell"],
                "end_reason": info["end_reason"]}
