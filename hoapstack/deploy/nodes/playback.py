"""The robot-side joint-trajectory player (``--mode joint-trajectory``).

When a policy node serves a joint trajectory (:mod:`hoapstack.deploy.trajectory`), the
robot node fetches it before activating, checks it (every target inside its joint's
limits, every step within its speed limit, the first row where the robot stands) and
plays it one row per 1 ms tick *without* the whole-body controller: the recorded targets
go to the servos as they are, open loop. After the last row it holds that row.

A refused trajectory (a limit, a speed, a gap, chunks missing or foreign) is refused
before anything moves: an ERROR Event names the joint and the tick, the servos are never
written, and the summary says ``trajectory_refused``. Estop and signals stop the play as
they stop the controller: hold the last target for ``stop_hold``, then deactivate.

The run is judged as the task's (ball momentum from the fist's contacts, the same fall
criteria and the capture point at ``t_end``), so it compares with the nominal run.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import zenoh

from hoapstack.constants import TICK
from hoapstack.deploy.errors import PayloadRejected
from hoapstack.deploy.nodes.inbox import YieldGil
from hoapstack.deploy.nodes.robot import RobotNode
from hoapstack.deploy.nodes.robot_wire import TRACKING, lifecycle_code
from hoapstack.deploy.nodes.scenario import DeployedPunch
from hoapstack.deploy.trajectory import (
    JointTrajectoryChunk,
    TrajectoryRefused,
    assemble,
    check_trajectory,
    trajectory_key,
)
from hoapstack.deploy.validate import receive
from hoapstack.hal.capabilities import HasBall, Paced, require
from hoapstack.hal.lifecycle import State
from hoapstack.hal.registry import make_backend
from hoapstack.hal.types import JointCommand
from hoapstack.learning.task import fall_criteria
from hoapstack.runtime.ball import BallSpeed
from hoapstack.runtime.falls import FallDetector
from hoapstack.runtime.loop import TickLoop

FETCH_TIMEOUT = 2.0
"""Longest wait for the served trajectory's replies [s, wall]."""


class TrajectoryPlayer:
    """Fetches and plays a served joint trajectory for one robot node.

    Args:
        node: the robot node (its bus, inbox, Events and figures).
    """

    def __init__(self, node: RobotNode):
        self.node = node
        self.q: np.ndarray | None = None
        self.refused: str | None = None

    def fetch(self, timeout: float = FETCH_TIMEOUT) -> bool:
        """Ask the policy nodes for a trajectory; True if one was served (even a bad one)."""
        bus = self.node.wire.bus
        replies = bus.session.get(trajectory_key(bus.keys.prefix), timeout=timeout,
                                  consolidation=zenoh.ConsolidationMode.NONE)
        parts, served = [], False
        try:
            for reply in replies:
                if reply.ok is None:
                    continue
                served = True
                parts.append(receive(JointTrajectoryChunk, reply.ok.payload.to_bytes(),
                                     robot_id=bus.keys.robot_id))
            if served:
                self.q = assemble(parts)
        except PayloadRejected as err:
            self.refused = f"joint trajectory refused: {err.reason} ({err.code})"
        return served

    def play(self, env: DeployedPunch) -> dict[str, Any]:
        """Check, then play the fetched trajectory on a fresh backend; the node's summary."""
        node, cfg = self.node, self.node.config
        wire, model, T = node.wire, env.model, env.task
        names = tuple(model.joint_names)
        if self.refused is None and self.q is not None:
            try:
                check_trajectory(self.q, names, model.lower, model.upper, model.velocity_limit)
            except TrajectoryRefused as err:
                self.refused = str(err)
        if self.refused is not None or self.q is None:
            return self._refused()
        q = self.q
        duration = cfg.duration if cfg.duration is not None else T.t_end + cfg.hold_after
        b = make_backend(env.backend_name, model, **env.backend_fields)
        loop = TickLoop(b, [YieldGil()])  # commands and stops get in between two ticks
        node.guard.attach(b)
        falls = FallDetector(fall_criteria(T), model, polygon=env.polygon)
        figures, ended, stopped_by, stop_ms = node.figures, None, None, None
        ball, k, t0 = BallSpeed(), 0, time.monotonic()
        try:
            b.configure()
            b.activate()
            mass = require(b, HasBall, "hold a ball").ball_mass()
            frame = b.read()
            try:  # nothing has been written yet: a refusal here moves nothing
                check_trajectory(q, names, model.lower, model.upper, model.velocity_limit,
                                 start=frame.q)
            except TrajectoryRefused as err:
                self.refused = str(err)
                return self._refused()
            figures.lifecycle, figures.mode = lifecycle_code(State.ACTIVE), TRACKING
            wire.event("INFO", f"playing a joint trajectory of {len(q)} ticks without the "
                               "whole-body controller")
            end_tick = round(T.t_end / TICK)
            while k * TICK < duration - 1e-9:
                reason = node.inbox.stop_reason()
                if reason is not None:
                    stopped_by = reason
                    stop_ms = self._stop(loop, q[min(k, len(q) - 1)], reason)
                    break
                loop.between()
                if k:
                    frame = loop.read()
                loop.write(frame, JointCommand(q[min(k, len(q) - 1)].copy()))
                if ended is None:
                    ended = falls.see(frame)
                if frame.truth is not None:  # the task's rule: only speed the fist gives
                    ball.see(frame.truth)
                k += 1
                if k == end_tick and ended is None:
                    ended = falls.cannot_stop()
                if k % node.every == 0:
                    com = model.com(frame.q, model.standing_base(frame.q))  # feet flat
                    wire.publish_state(frame.t, k, com, np.zeros(3), np.zeros(2), frame.q)
        finally:
            wall = time.monotonic() - t0
            overruns = b.late_tick_count() if isinstance(b, Paced) else 0
            b.close()
            figures.lifecycle = lifecycle_code(State.FINALIZED)
            wire.event("INFO", "finalized")
        return self._summary(
            k, wall=wall, fell=ended is not None, ended_held=ended is None,
            overruns=overruns, ball_momentum=ball.momentum(mass), end_reason=ended or "time",
            stopped_by=stopped_by, estop_receipt_to_stop_ms=stop_ms)

    def _stop(self, loop: TickLoop, hold: np.ndarray, reason: str) -> float | None:
        """Hold the last target for ``stop_hold``, then deactivate; receipt -> stop [ms]."""
        node = self.node
        if reason == "estop":  # the joints held now; the ticks below write the held targets
            node.guard.hold(loop.backend)
        node.wire.event("WARN", f"{reason}: holding the last target, then deactivate")
        for _ in range(max(1, round(node.config.stop_hold / TICK))):
            loop.write(loop.read(), JointCommand(hold.copy()))
        loop.backend.deactivate()
        node.figures.lifecycle = lifecycle_code(State.INACTIVE)
        received = node.inbox.estop_received_at
        return None if received is None else (time.monotonic() - received) * 1e3

    def _refused(self) -> dict[str, Any]:
        self.node.wire.event("ERROR", f"{self.refused}; nothing moved")
        return self._summary(0, ended_held=False)

    def _summary(self, ticks: int, wall: float = 0.0, **run: Any) -> dict[str, Any]:
        """The node's summary of a play of ``ticks`` ticks in ``wall`` seconds."""
        figures = {"fell": None, "ticks": ticks, "t": ticks * TICK, "robot_ticks": ticks,
                   "wall": wall, "overruns": 0, "ball_momentum": None, "end_reason": None,
                   "stopped_by": None, "estop_receipt_to_stop_ms": None,
                   "mode": "joint-trajectory",
                   "trajectory_ticks": 0 if self.q is None else len(self.q),
                   "trajectory_refused": self.refused}
        return self.node.summary(**(figures | run))
