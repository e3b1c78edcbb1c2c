"""The robot node: HAL backend + whole-body controller at 1 kHz in one process, over Zenoh.

The loop never waits on the network: received commands and stops arrive in an
:class:`~.inbox.Inbox` from Zenoh's threads. Time is the robot's clock, the frames' stamps;
the state it publishes carries the *task* clock (``tick`` = ticks since the controller
took over), which is what the policy's decisions are timed by.

Lifecycle (every phase change an Event; docs/deploy.md):

1. configure (the device; the learned file's URDF/calibration hash was checked on load);
2. ``clock="realtime"`` (default): activate, ramp from the targets in force to the stance
   over ``ramp`` seconds, settle, wait (bounded) for a policy node, hand over bumplessly to
   the controller (``Controller.take_over``); ``clock="lockstep"`` keeps PunchEnv's start
   (waits for the policy first, then the controller starts on the first frame), because
   that is the start ``hoapstack eval`` measured and the run must equal it to 1e-9;
3. the task: the ball punch (:mod:`.scenario`, a backend that can hold a ball) or, on a
   robot without one (``hoap2``), the no-ball task (:mod:`.noball`, on
   :class:`~hoapstack.runtime.sequence.RobotSequence`): hold until ``t_start``, the policy's
   CoM velocity along psi every 50 ms until ``t_end``, then hold; with ``task="punch"`` the
   fist strikes there too (the paper's toy car, measured outside);
4. stop: decelerate the CoM to rest, hold, freeze the targets, deactivate.

In the decision window the newest valid command is used while fresh
(:class:`~hoapstack.deploy.watchdog.StalenessWatchdog`, 100 ms of robot clock); a stale
stream decelerates to a hold (:class:`~hoapstack.runtime.blend.HoldBlend`), fresh commands
fade back in. Every tick's CoM reference then passes the reference governor
(:mod:`hoapstack.wholebody.governor`): clipped, and counted in ``commands_clipped``, where
it would take the CoM reference out of the shrunk support polygon or change faster than
the governor allows. Lockstep waits at each decision for the command answering it. An estop
holds the joints within one tick of its receipt (:mod:`hoapstack.deploy.estop_guard`: the
loop between two ticks, or the guard's own thread when the loop has not acted within a tick;
on the serial HOAP-2 also the device's ESTOP frame), is acknowledged to its sender, and ends
the run (held ``stop_hold``, deactivate); SIGINT/SIGTERM stop it as the end does
(decelerate, hold, deactivate). Never a jump.
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hoapstack.constants import TICK
from hoapstack.deploy.bus import Bus
from hoapstack.deploy.command_gate import CommandGate, GateRules, link_names
from hoapstack.deploy.estop_guard import EStopGuard
from hoapstack.deploy.nodes.handovers import ForceSteps
from hoapstack.deploy.nodes.inbox import Inbox, RateBudget, YieldGil
from hoapstack.deploy.nodes.robot_wire import LoopFigures, RobotWire
from hoapstack.deploy.record.tap import RunRecording
from hoapstack.deploy.watchdog import StalenessWatchdog
from hoapstack.hal.capabilities import HasBall
from hoapstack.hal.registry import backend_class
from hoapstack.hal.types import SensorFrame
from hoapstack.runtime.loop import Hook
from hoapstack.wholebody.governor import GovernorConfig, ReferenceGovernor
from hoapstack.wholebody.references import ComReference

CLOCKS = ("realtime", "lockstep")
TASKS = ("auto", "punch", "no-ball")


@dataclass(frozen=True)
class RobotNodeConfig:
    """How the robot node runs (times in seconds).

    Attributes:
        backend: registered backend name; backend_options: its config fields.
        clock: "realtime" (the backend paces) or "lockstep" (wait for each decision).
        task: "punch", "no-ball", or "auto" (punch where there is a ball). On a robot
            without a simulated ball (``hoap2``) "punch" strikes with the fist in the
            no-ball sequence: what it hits is measured outside (:mod:`.noball`).
        ramp: start-up ramp to the stance (robot clock); settle: the stance held after it.
        state_rate: RobotState publication rate [Hz] of robot clock.
        stale_timeout: a command older than this (robot clock) is stale.
        lockstep_timeout: longest wait for a decision's command (wall clock).
        wait_policy: longest wait for a policy node's token (wall).
        duration: task-clock run length before the stop; None: t_end + ``hold_after``.
        hold_after: hold after the task ends.
        stop_hold: hold before deactivating on an estop.
        blend: CoM reference blends (stale, resume, stop) [s].
        stop_time: decelerate and hold before freezing the targets (end, signal).
        held_time: frozen targets before deactivating.
        record: MCAP file to record the run to (None: no recording).
        policy: the learned file this node read its task from (the recording's
            ``policy_sha256``; ``run_robot`` sets it).
    """

    backend: str = "dart"
    backend_options: dict[str, Any] = field(default_factory=dict)
    clock: str = "realtime"
    task: str = "auto"
    ramp: float = 3.0
    settle: float = 0.5
    state_rate: float = 100.0
    stale_timeout: float = 0.1
    lockstep_timeout: float = 2.0
    wait_policy: float = 20.0
    duration: float | None = None
    hold_after: float = 0.5
    stop_hold: float = 0.01
    blend: float = 0.2
    stop_time: float = 0.5
    held_time: float = 0.2
    record: str | None = None
    policy: str | None = None

    def __post_init__(self) -> None:
        if self.clock not in CLOCKS:
            raise ValueError(f"clock must be one of {CLOCKS}, got {self.clock!r}")
        if self.task not in TASKS:
            raise ValueError(f"task must be one of {TASKS}, got {self.task!r}")

    def resolved_task(self) -> str:
        """"punch" or "no-ball" for this backend."""
        if self.task != "auto":
            return self.task
        return "punch" if self.has_ball() else "no-ball"

    def has_ball(self) -> bool:
        """Whether the backend simulates a ball (and measures the punch itself)."""
        return issubclass(backend_class(self.backend), HasBall)


@contextlib.contextmanager
def stop_on_signals(inbox: Inbox) -> Iterator[None]:
    """SIGINT/SIGTERM ask the loop to stop (a controlled hold) instead of killing it."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    sigs = (signal.SIGINT, signal.SIGTERM)
    old = {sig: signal.signal(sig, lambda *_: inbox.interrupt()) for sig in sigs}
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


class RobotNode:
    """One robot node on an open bus, running the learned task (see the module docstring).

    Args:
        bus: the node's bus (its robot id scopes every key).
        task: the learned file's task dict (``Learned.task``).
        config: how to run.
    """

    def __init__(self, bus: Bus, task: dict, config: RobotNodeConfig):
        self.config, self.task_dict = config, task
        conf = {"command": "deploy", "robot_node": dict(vars(config)), "task": task,
                "bus": bus.description}
        policy = Path(config.policy) if config.policy is not None else None
        # a flood of rejected payloads is recorded at a bounded rate (every one counted)
        self.recording = RunRecording(config.record, bus.keys.robot_id, conf, policy,
                                      rejections=RateBudget())
        # obeys one policy session; every receipt taken is recorded
        self.inbox = Inbox(CommandGate(GateRules.for_task(task),
                                       peers=lambda: link_names(bus.session)),
                           listener=self.recording)
        self.figures = LoopFigures()
        self.wire = RobotWire(bus, self.inbox, self.figures, self.recording)
        self.guard = EStopGuard(bus)
        self.watchdog = StalenessWatchdog(config.stale_timeout)
        self.forces = ForceSteps()
        # every tick's CoM reference passes it: clipped where it would leave the polygon
        self.governor = ReferenceGovernor(GovernorConfig(v_max=float(task["task"]["v_max"])))
        self.phases: list[dict[str, Any]] = []
        self.every = max(1, round(1.0 / (config.state_rate * TICK)))
        self._seen_seq: tuple[int, int] | None = None
        self.t0_wall = 0.0
        self._last_progress = -1.0

    # -- recording (docs/recording.md) ----------------------------------------------------
    def loop_hooks(self, backend: Any, controller: Any) -> list[Hook]:
        """The hooks of every tick loop of the run on ``backend``: the reference governor
        (every controller tick's CoM reference, against ``controller``'s support polygon),
        the recording's tap (``config.record``; opened now, ``controller``'s configuration
        in it), then the GIL hand-over (commands and stops get in between two ticks). Call
        once the backend is configured, before its first write."""
        tap = self.recording.start(backend, controller)
        return [GovernedReference(self.governor, controller),
                *([tap] if tap is not None else []), YieldGil()]

    def stop_recording(self) -> None:
        """The run has stopped: take no more payloads, then finish the file (idempotent)."""
        self.inbox.close()
        self.recording.stop()

    # -- shared by both tasks -------------------------------------------------------------
    def phase(self, name: str, t: float, detail: str = "", level: str = "INFO") -> None:
        """Record and publish a phase change (robot-clock ``t`` [s]); hand-overs are marked
        for the force-step figures."""
        self.phases.append({"phase": name, "t": round(t, 4), "detail": detail})
        self.wire.event(level, f"phase {name} at t={t:.3f} s" + (f": {detail}" if detail else ""))
        if name in ("start", "stale", "resume", "stop"):
            self.forces.mark(name)

    def fresh_velocity(self, now: float) -> float | None:
        """Realtime: the newest valid command's velocity [m/s] while fresh at robot time
        ``now`` [s], else None."""
        cmd = self.inbox.latest
        if cmd is not None and (cmd.seq, cmd.observed_tick) != self._seen_seq:
            self._seen_seq = (cmd.seq, cmd.observed_tick)
            self.watchdog.feed(now)  # receipt on the robot's clock (this tick)
        if cmd is not None and self.watchdog.check(now):
            return float(cmd.velocity)
        return None

    def decide(self, tick: int) -> float | None:
        """Lockstep: wait for the command answering task tick ``tick``; its velocity or None."""
        policies = self.wire.policies
        cmd = self.inbox.wait_for_tick(tick, self.config.lockstep_timeout,
                                       give_up=lambda: not policies.alive)
        return cmd.velocity if cmd is not None and cmd.observed_tick == tick else None

    def wait_policy(self) -> bool:
        """Wait (wall clock, bounded) for a policy node's token; False if none came."""
        deadline = time.monotonic() + self.config.wait_policy
        while time.monotonic() < deadline and self.inbox.stop_reason() is None:
            if self.wire.policies.wait(bool, 0.1):
                return True
        return False

    def progress(self, t: float, ticks: int, overruns: int) -> None:
        """Every 100 ticks: the status figures (a Status recorded); every 0.5 s of task
        clock a DEBUG Event."""
        f = self.figures
        wall = time.monotonic() - self.t0_wall
        f.tick_rate = ticks / wall if wall > 0 else 0.0
        f.overruns = overruns
        if self.recording.active:
            self.wire.status()  # recorded at 10 Hz (the wire's listener)
        if t - self._last_progress >= 0.5 - 1e-9:
            self._last_progress = t
            self.wire.event("DEBUG", f"t={t:.2f} s, {f.tick_rate:.0f} ticks/s, commands "
                                     f"{self.inbox.received}, rejected "
                                     f"{sum(self.inbox.rejected.values())}, stale "
                                     f"{f.stale_events}")

    def summary(self, **run: Any) -> dict[str, Any]:
        """The run's JSON summary: ``run``'s figures plus the node's counters."""
        p50, p99 = self.inbox.latency_us()
        wall = run.pop("wall")
        rate = run["robot_ticks"] / wall if wall > 0 else 0.0
        return run | {
            "tick_rate": rate, "rate_fraction": rate * TICK,
            "commands_received": self.inbox.received,
            "commands_after_stop": self.inbox.after_close,
            "commands_rejected": sum(self.inbox.rejected.values()),
            "commands_rejected_by": dict(self.inbox.rejected),
            "estops_rejected_by": dict(self.inbox.estop_rejected),
            "policy_binding": self.inbox.gate.summary(),
            "stale_events": self.figures.stale_events,
            "commands_clipped": self.governor.commands_clipped,
            "governor_ticks_clipped": self.governor.ticks_clipped,
            "handover_max_force_step_n": self.forces.summary(),
            "phases": self.phases,
            "latency_us_p50": p50, "latency_us_p99": p99, "clock": self.config.clock,
            "backend": self.config.backend, "robot_id": self.wire.robot_id,
            "recording": self.config.record,
        } | self.guard.summary()


class GovernedReference(Hook):
    """The reference governor as the loop's ``reference`` hook: the CoM reference of every
    controller tick, governed against the controller's support polygon (fixed at its first
    frame; :meth:`~hoapstack.wholebody.governor.ReferenceGovernor.govern`). What it returns
    is what the controller tracks and what the recording shows.

    Args:
        governor: the node's governor (its counters are the summary's).
        controller: the controller the loop ticks.
    """

    def __init__(self, governor: ReferenceGovernor, controller: Any):
        self.governor, self.controller = governor, controller

    def reference(self, frame: SensorFrame, ref: ComReference | None
                  ) -> ComReference | None:
        return self.governor.govern(ref, self.controller.polygon)
