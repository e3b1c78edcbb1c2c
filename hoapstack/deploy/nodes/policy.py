"""The policy node: a learned CoM policy answering the robot's published state.

It subscribes to ``RobotState`` and, at each decision of the learned task (from
``t_start`` every ``decision_dt`` = 50 ms, i.e. 20 Hz of robot clock, until ``t_end``),
sends a :class:`~hoapstack.deploy.messages.ComVelocityCommand` answering the first state at
or past that decision (``observed_tick``). Decisions follow the robot's clock, not this
host's: a robot running below real time still gets one command per 50 ms of its time.

Modes:

- ``feedback``: the paper's policy, mu(x, t) = theta^T phi(x, t) on the live CoM estimate
  x (clipped to the observation box) and t = tick * 1 ms, clipped to ``v_max``. This is
  exactly what ``hoapstack eval`` computes, so a lock-stepped run reproduces it.
- ``com-trajectory``: open loop, the nominal run's CoM velocity commands streamed by the
  robot's time: a decision at tick k gets the command the nominal run applied at tick k,
  whatever the state. The learned file's ``nominal_command`` column holds them; a file made
  before the column has them reconstructed from the recorded true CoM through the policy
  (:func:`~hoapstack.learning.export.decision_commands`; within 1.1e-5 m/s of the exact ones
  for examples/learned.npz). (Differences of the recorded CoM, used before, are the CoM's
  true velocity, not the commands: replayed open loop they tipped the robot over.)

- ``joint-trajectory``: the nominal run's joint targets, checked against the joint limits
  and speeds here (:func:`~hoapstack.deploy.trajectory.check_trajectory`: a bad one is
  refused before the node starts, one line naming the joint and the tick) and served once
  to the robot, which checks them again and plays them without the whole-body controller
  (:mod:`.playback`). No CoM commands are sent in this mode.

The node follows the robot node's liveliness token and says on stderr when
the robot goes (within the transport lease, at once for a killed process) and comes back;
a restarted robot (its tick goes back) is answered from its first decision again.
"""

from __future__ import annotations

import sys
import threading
import time
from collections import deque
from typing import Any

import numpy as np
import zenoh

from hoapstack.constants import TICK
from hoapstack.deploy.bus import Bus
from hoapstack.deploy.command_gate import source_info
from hoapstack.deploy.errors import PayloadRejected
from hoapstack.deploy.messages import ComVelocityCommand, RobotState
from hoapstack.deploy.trajectory import JointTrajectoryChunk, chunks, trajectory_key
from hoapstack.learning.export import Learned, decision_commands

POLICY_MODES = ("feedback", "com-trajectory", "joint-trajectory")


class PolicyNode:
    """Sends the learned policy's CoM velocity from the robot's state (module docstring).

    Args:
        bus: the node's bus.
        learned: the validated learned file.
        mode: one of :data:`POLICY_MODES`.
        name: this node's name (its liveliness token's last chunk).
    """

    def __init__(self, bus: Bus, learned: Learned, mode: str = "feedback", name: str = "policy"):
        if mode not in POLICY_MODES:
            raise ValueError(f"mode must be one of {POLICY_MODES}, got {mode!r}")
        k = bus.keys
        self.robot_id, self.mode, self.learned = k.robot_id, mode, learned
        T = learned.task["task"]
        self.v_max = float(T["v_max"])
        self.first = round(T["t_start"] / TICK)
        self.every = round(T["decision_dt"] / TICK)
        self.end = round(T["t_end"] / TICK)
        self.policy = learned.policy()
        self.commands = (learned.nominal_command if learned.nominal_command is not None
                         else decision_commands(self.policy, learned.nominal_com[:, 0],
                                                learned.task))
        self._lock = threading.Lock()
        self._next, self._last_tick = self.first, -1
        self.sent = self.states = 0
        self.rejected: dict[str, int] = {}
        self.robot_lost = self.robot_found = 0
        self.lost_at: deque[float] = deque(maxlen=100)
        """``time.time()`` of each noticed loss of the robot node (the last 100: a flapping
        link must not grow it)."""
        self._pub = bus.publisher(k.cmd_com_velocity, ComVelocityCommand)
        self._sub = bus.subscribe(k.state, RobotState, self._on_state, self._on_reject)
        self.robot = bus.watch(k.alive_robot, self._on_robot)
        self.served = 0
        self._queryable = self._serve_trajectory(bus) if mode == "joint-trajectory" else None
        # Declared last (after the trajectory's queryable): a robot that sees it can fetch.
        # Kept for the node's lifetime: Zenoh undeclares a token whose object is dropped.
        self._token = bus.token(k.alive_policy(name))

    def velocity(self, state: RobotState) -> float:
        """The command [m/s] for a decision at ``state``."""
        if self.mode == "feedback":
            x = float(np.clip(state.com[0], -0.2, 0.2))  # the task's observation box
            a = float(self.policy.mean(np.array([x, state.tick * TICK])))
        else:  # open loop: by the robot's time only
            a = float(self.commands[state.tick]) if state.tick < len(self.commands) else 0.0
        return min(max(a, -self.v_max), self.v_max)

    def _serve_trajectory(self, bus: Bus) -> Any:
        """Check the nominal joint targets, then serve them in chunks to the robot's get."""
        from hoapstack.deploy.trajectory import check_trajectory
        from hoapstack.model import Hoap2Model  # only this mode needs the limits

        model = Hoap2Model()
        q = np.asarray(self.learned.nominal_q_target)
        check_trajectory(q, tuple(model.joint_names), model.lower, model.upper,
                         model.velocity_limit)
        key = trajectory_key(bus.keys.prefix)
        payloads = [c.encode() for c in chunks(self.robot_id, q, stamp=time.time())]
        encoding = zenoh.Encoding.APPLICATION_CDR.with_schema(JointTrajectoryChunk.NAME)

        def reply(query: zenoh.Query) -> None:
            for data in payloads:
                query.reply(key, data, encoding=encoding)
            with self._lock:
                self.served += 1
            _say(f"joint trajectory of {len(q)} ticks served ({len(payloads)} chunks)")

        return bus.session.declare_queryable(key, reply)

    # -- Zenoh threads ------------------------------------------------------------------
    def _on_state(self, state: RobotState) -> None:
        t0 = time.perf_counter()
        with self._lock:
            self.states += 1
            if state.tick < self._last_tick:  # a restarted robot node counts from 0 again
                self._next = self.first
            self._last_tick = state.tick
            if self.mode == "joint-trajectory" or not self._next <= state.tick < self.end:
                return
            self._next = self.first + ((state.tick - self.first) // self.every + 1) * self.every
            v = self.velocity(state)
            self.sent += 1
            seq = self.sent
        took = min(time.perf_counter() - t0, 0.05)
        cmd = ComVelocityCommand(self.robot_id, seq, time.time(), velocity=v, decision_time=took,
                                 observed_tick=state.tick, observed_t=state.t)
        # the source info names this session: the robot binds to it (deploy/command_gate.py)
        self._pub.put(cmd.encode(), source_info=source_info(self._pub, seq))

    def _on_reject(self, err: PayloadRejected) -> None:
        with self._lock:
            self.rejected[str(err.code)] = self.rejected.get(str(err.code), 0) + 1

    def _on_robot(self, key: str, alive: bool) -> None:
        now = time.time()
        if alive:
            self.robot_found += 1
            if self.robot_lost:
                _say(f"robot node {self.robot_id} is back (liveliness token at {now:.6f})")
        else:
            self.robot_lost += 1
            self.lost_at.append(now)
            _say(f"robot node {self.robot_id} lost: its liveliness token went at {now:.6f}")

    # -- the node ---------------------------------------------------------------------------
    def run(self, duration: float | None = None, stop: threading.Event | None = None) -> dict:
        """Serve until ``duration`` [s, wall] passes or ``stop`` is set; return the summary."""
        stop = stop or threading.Event()
        deadline = None if duration is None else time.monotonic() + duration
        while not stop.wait(0.05):
            if deadline is not None and time.monotonic() >= deadline:
                break
        return self.summary()

    def summary(self) -> dict[str, Any]:
        with self._lock:
            return {"mode": self.mode, "commands_sent": self.sent, "states_received": self.states,
                    "states_rejected": dict(self.rejected), "robot_lost": self.robot_lost,
                    "robot_found": self.robot_found, "lost_at": list(self.lost_at),
                    "trajectories_served": self.served}


def _say(text: str) -> None:
    print(f"policy: {text}", file=sys.stderr, flush=True)
