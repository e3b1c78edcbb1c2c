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
from hoapstack.deploy.errors import PayloadRejected
from hoapstack.deploy.estop_guard import EStopGuard
from hoapstack.deploy.messages import LEVELS, ComVelocityCommand, Event, RobotState
from hoapstack.deploy.nodes.handovers import ForceSteps
from hoapstack.deploy.nodes.inbox import Inbox, RateBudget
from hoapstack.deploy.nodes.robot_wire import LoopFigures, RobotWire
from hoapstack.deploy.record import channels as ch
from hoapstack.deploy.record.tap import RecordedPublisher, recording
from hoapstack.deploy.watchdog import StalenessWatchdog
from hoapstack.hal.capabilities import HasBall
from hoapstack.hal.registry import backend_class
from hoapstack.wholebody.governor import GovernorConfig, ReferenceGovernor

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
def _signals(inbox: Inbox) -> Iterator[None]:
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
        self.inbox = Inbox(CommandGate(GateRules.for_task(task),  # obeys one policy session
                                       peers=lambda: link_names(bus.session)))
        self._recording: Any = None  # (context, RecordingTap) while recording
        # a received payload is counted and recorded under one lock, and none is taken once
        # the run has stopped (stop_recording): the summary's counts are the file's
        self._rx = threading.Lock()
        self._rx_closed = False
        self.commands_after_stop = 0  # valid commands that arrived after the run stopped
        self._clock: Any = lambda: 0.0  # robot clock [s] for the recorded messages
        self._inbox_command = self.inbox.on_command
        self.inbox.on_command = self._on_command  # type: ignore[method-assign]  # recorded
        self._inbox_rejected = {"command": self.inbox.on_command_rejected,
                                "estop": self.inbox.on_estop_rejected}
        self._rejections = 0  # rejected payloads recorded
        self._rejection_events = RateBudget()
        self.inbox.on_command_rejected = (  # type: ignore[method-assign]
            lambda err: self._on_rejected("command", err))
        self.inbox.on_estop_rejected = (  # type: ignore[method-assign]
            lambda err: self._on_rejected("estop", err))
        self.figures = LoopFigures()
        self.wire = RobotWire(bus, self.inbox, self.figures)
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
    def start_recording(self, backend: Any, controller: Any) -> None:
        """Record every tick of ``backend`` (and ``controller``'s inputs) to ``config.record``.
        Call once the backend is active, before its first write."""
        if self.config.record is None or self._recording is not None:
            return
        conf = {"command": "deploy", "robot_node": dict(vars(self.config)),
                "task": self.task_dict, "bus": self.wire.bus.description}
        policy = Path(self.config.policy) if self.config.policy is not None else None
        ctx = recording(self.config.record, backend, controller, robot_id=self.wire.robot_id,
                        configuration=conf, policy=policy)
        tap = ctx.__enter__()
        self._recording = (ctx, tap)

        def clock() -> float:  # robot clock: the frame the backend last read
            frame = backend.last_frame
            return float(frame.t) if frame is not None else 0.0

        self._clock = clock
        # the bytes published are recorded as sent (RobotWire builds and puts them)
        wire = self.wire
        wire._state_pub = RecordedPublisher(  # type: ignore[assignment]
            wire._state_pub, tap.recorder, ch.STATE, RobotState.NAME, clock)
        wire._event_pub = RecordedPublisher(  # type: ignore[assignment]
            wire._event_pub, tap.recorder, ch.EVENTS, Event.NAME, clock)
        # every Status made: the queryable's replies and the loop's 10 Hz (progress)
        wire.on_status = lambda msg: tap.recorder.record(ch.STATUS, msg, clock())

    def _on_command(self, cmd: ComVelocityCommand) -> None:
        """A valid command from Zenoh's thread: to the inbox, and recorded with its receipt
        (after the run has stopped: only counted in ``commands_after_stop``)."""
        with self._rx:
            if self._rx_closed:
                self.commands_after_stop += 1
                return
            self._inbox_command(cmd)
            rec = self._recording
            if rec is not None:
                rec[1].recorder.command(cmd.encode(), cmd, self._clock(),
                                        age=time.time() - cmd.stamp)  # stamps are wall clock

    def _on_rejected(self, what: str, err: PayloadRejected) -> None:
        """A rejected payload from Zenoh's thread: counted by the inbox and, recording, an
        event on ``/rejected`` (code, size, the count so far; logged at the receipt's robot
        clock, stamped with the wall clock). Not published: a flood of garbage must not
        become a flood of events on the network."""
        with self._rx:
            if self._rx_closed:
                return
            self._inbox_rejected[what](err)
            rec = self._recording
            if rec is None or not self._rejection_events.take(f"{what}/{err.code}",
                                                              time.monotonic()):
                return  # counted; a flood is recorded at a bounded rate (RateBudget)
            counts = self.inbox.rejected if what == "command" else self.inbox.estop_rejected
            self._rejections += 1
            text = (f"rejected {what} payload: code={err.code} size={err.size} bytes, "
                    f"{sum(counts.values())} {what} payloads rejected so far: {err.reason}")
            rec[1].recorder.record(ch.REJECTED, Event(
                self.wire.robot_id, self._rejections, time.time(), level=LEVELS["WARN"],
                source="robot/inbox", text=text[:Event.MAX_STRING]), self._clock())

    def stop_recording(self) -> None:
        """The run has stopped: take no more payloads, then finish the file (idempotent)."""
        with self._rx:
            self._rx_closed = True
        if self._recording is not None:
            ctx, self._recording = self._recording[0], None
            wire = self.wire
            wire.on_status = None
            for name in ("_state_pub", "_event_pub"):
                pub = getattr(wire, name)
                if isinstance(pub, RecordedPublisher):
                    setattr(wire, name, pub.inner)
            ctx.__exit__(None, None, None)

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
        if self._recording is not None:
            self.wire.status()  # recorded at 10 Hz (on_status)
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
            "commands_after_stop": self.commands_after_stop,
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

    # -- the run --------------------------------------------------------------------------
    def run(self) -> dict[str, Any]:
        """Run the task, then stop; return the summary (``fell``, ``ticks``, ``overruns``,
        ``commands_received``, ``commands_rejected``, ``stale_events``, ``ball_momentum``,
        ``handover_max_force_step_n``, ``latency_us_p50``/``p99``, ...)."""
        self.guard.start()
        try:
            with _signals(self.inbox):
                punch = self.config.resolved_task() == "punch"
                if punch and self.config.has_ball():
                    from hoapstack.deploy.nodes.punch import run_punch
                    return run_punch(self)
                from hoapstack.deploy.nodes.noball import run_no_ball
                return run_no_ball(self, punch=punch)
        finally:
            self.guard.close()
