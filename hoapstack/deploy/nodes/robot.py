"""The robot node: HAL backend + whole-body controller at 1 kHz in one process, over Zenoh.

The loop runs the learned task's scenario (:mod:`.scenario`) tick by tick and never waits
on the network: received commands and stops arrive in an :class:`~.inbox.Inbox` from
Zenoh's threads. Time is the robot's clock, the sensor frames' stamps.

In the decision window [t_start, t_end) the controller follows the policy's CoM velocity:

- ``clock="realtime"``: the backend paces the loop (``realtime=True``); every tick uses
  the newest valid command while it is fresh (:class:`~hoapstack.deploy.watchdog.
  StalenessWatchdog`, 100 ms of robot clock); a stale stream makes the controller hold the
  CoM where it is (an Event; fresh commands resume).
- ``clock="lockstep"`` (simulation): at each decision the node waits for the command that
  answers that decision's state (matched by tick), so the run is ``hoapstack eval``'s.
  While no policy token is alive, or after ``lockstep_timeout``, the decision holds instead.

An estop or SIGINT/SIGTERM ends the run between two ticks: a controlled hold of the CoM
where it is for ``stop_hold`` seconds, then ``deactivate``. Never a jump.
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

from hoapstack.constants import TICK
from hoapstack.deploy.bus import Bus
from hoapstack.deploy.nodes.inbox import Inbox
from hoapstack.deploy.nodes.robot_wire import (
    SAFE_HOLD,
    TRACKING,
    LoopFigures,
    RobotWire,
    lifecycle_code,
)
from hoapstack.deploy.nodes.scenario import DeployedPunch, StopRun
from hoapstack.deploy.watchdog import StalenessWatchdog
from hoapstack.hal.capabilities import Paced
from hoapstack.hal.lifecycle import State
from hoapstack.wholebody.references import ComReference

CLOCKS = ("realtime", "lockstep")


@dataclass(frozen=True)
class RobotNodeConfig:
    """How the robot node runs (times in seconds).

    Attributes:
        backend: registered backend name; backend_options: its config fields.
        clock: "realtime" (the backend paces) or "lockstep" (wait for each decision).
        state_rate: RobotState publication rate [Hz] of robot clock.
        stale_timeout: a command older than this (robot clock) is stale.
        lockstep_timeout: longest wait for a decision's command (wall clock).
        wait_policy: longest wait for a policy node's token before activating (wall).
        duration: robot-clock run length; None: the task's t_end + ``hold_after``.
        hold_after: hold after the task ends.
        stop_hold: controlled hold before deactivating on an estop or a signal.
    """

    backend: str = "dart"
    backend_options: dict[str, Any] = field(default_factory=dict)
    clock: str = "realtime"
    state_rate: float = 100.0
    stale_timeout: float = 0.1
    lockstep_timeout: float = 2.0
    wait_policy: float = 20.0
    duration: float | None = None
    hold_after: float = 0.5
    stop_hold: float = 0.01

    def __post_init__(self) -> None:
        if self.clock not in CLOCKS:
            raise ValueError(f"clock must be one of {CLOCKS}, got {self.clock!r}")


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
        self.inbox = Inbox()
        self.figures = LoopFigures()
        self.wire = RobotWire(bus, self.inbox, self.figures)
        self.watchdog = StalenessWatchdog(config.stale_timeout)
        self._every = max(1, round(1.0 / (config.state_rate * TICK)))
        self._seen_seq: tuple[int, int] | None = None
        self._hold: ComReference | None = None  # set while the command stream is stale
        self._decision: tuple[int, float | None] | None = None  # lockstep: tick, velocity
        self._t0_wall = 0.0
        self._last_progress = -1.0

    # -- the tick hook ------------------------------------------------------------------
    def before_tick(self, env: DeployedPunch, ref: ComReference | None) -> ComReference | None:
        reason = self.inbox.stop_reason()
        if reason is not None:
            raise StopRun(reason)
        if not env.in_decisions():
            return ref
        if self.config.clock == "lockstep":
            fresh = self._decision is not None and self._decision[1] is not None
        else:
            cmd = self.inbox.latest
            frame = env.robot.last_frame
            now = frame.t if frame is not None else env.t
            if cmd is not None and (cmd.seq, cmd.observed_tick) != self._seen_seq:
                self._seen_seq = (cmd.seq, cmd.observed_tick)
                self.watchdog.feed(now)  # receipt on the robot's clock (this tick)
            fresh = self.watchdog.check(now)
            if fresh and cmd is not None:
                ref = ComReference.along_psi(cmd.velocity)
        return self._fresh_or_hold(env, fresh, ref)

    def _fresh_or_hold(self, env: DeployedPunch, fresh: bool,
                       ref: ComReference | None) -> ComReference | None:
        if fresh:
            if self._hold is not None:
                self._hold = None
                self.wire.event("INFO", f"commands at t={env.t:.3f} s: tracking the policy")
            return ref
        if self._hold is None:
            self._hold = env.hold_here()
            started = self.watchdog.last is not None or self.config.clock == "lockstep"
            if started:
                self.figures.stale_events += 1
                self.wire.event("WARN", f"no valid command for {self.config.stale_timeout:g} s "
                                        f"at t={env.t:.3f} s: holding the CoM where it is")
        return self._hold

    def after_tick(self, env: DeployedPunch) -> None:
        f, tick = self.figures, env.tick
        frame = env.robot.last_frame
        if frame is None:  # a tick always reads a frame first
            return
        f.health, f.link = int(frame.health), frame.link
        held = self._hold is not None or env.ctrl.tripped is not None
        f.mode = SAFE_HOLD if held else TRACKING
        if tick % self._every == 0 or self._is_decision(env, tick):
            s = env.ctrl.state
            self.wire.publish_state(frame.t, tick, s.com, s.com_velocity, s.zmp, frame.q)
        if tick % 100 == 0:
            wall = time.monotonic() - self._t0_wall
            f.tick_rate = tick / wall if wall > 0 else 0.0
            robot = env.robot
            f.overruns = robot.late_tick_count() if isinstance(robot, Paced) else 0
            if env.t - self._last_progress >= 0.5 - 1e-9:
                self._last_progress = env.t
                self.wire.event("DEBUG", f"t={env.t:.2f} s, {f.tick_rate:.0f} ticks/s, "
                                         f"commands {self.inbox.received}, rejected "
                                         f"{sum(self.inbox.rejected.values())}, stale "
                                         f"{f.stale_events}")

    def _is_decision(self, env: DeployedPunch, tick: int) -> bool:
        T = env.task
        first, every = round(T.t_start / TICK), round(T.decision_dt / TICK)
        return first <= tick < round(T.t_end / TICK) and (tick - first) % every == 0

    # -- the run --------------------------------------------------------------------------
    def _decide(self, env: DeployedPunch) -> float:
        """Lockstep: wait for the command answering this decision; its velocity (0 held)."""
        tick = env.tick
        policies = self.wire.policies
        cmd = self.inbox.wait_for_tick(tick, self.config.lockstep_timeout,
                                       give_up=lambda: not policies.alive)
        velocity = cmd.velocity if cmd is not None and cmd.observed_tick == tick else None
        self._decision = (tick, velocity)
        return 0.0 if velocity is None else velocity

    def _wait_policy(self) -> bool:
        """Wait (wall clock, bounded) for a policy node's token; False if none came."""
        deadline = time.monotonic() + self.config.wait_policy
        while time.monotonic() < deadline and self.inbox.stop_reason() is None:
            if self.wire.policies.wait(bool, 0.1):
                return True
        return False

    def _controlled_stop(self, env: DeployedPunch, reason: str) -> float | None:
        """Hold the CoM where it is for ``stop_hold``, then deactivate; receipt -> stop [ms]."""
        self.wire.event("WARN", f"{reason}: controlled hold, then deactivate")
        hold = env.hold_here()
        for _ in range(max(1, round(self.config.stop_hold / TICK))):
            env.plain_tick(hold)
        env.robot.deactivate()
        received = self.inbox.estop_received_at
        stop_ms = None if received is None else (time.monotonic() - received) * 1e3
        self.figures.lifecycle = lifecycle_code(State.INACTIVE)
        self.wire.event("WARN", f"stopped ({reason}) at t={env.t:.3f} s")
        return stop_ms

    def run(self) -> dict[str, Any]:
        """Run the task, then hold; return the summary (``fell``, ``ticks``, ``overruns``,
        ``commands_received``, ``commands_rejected``, ``stale_events``, ``ball_momentum``,
        ``latency_us_p50``/``p99``, ...). SIGINT/SIGTERM stop it as an estop does."""
        with _signals(self.inbox):
            return self._run()

    def _run(self) -> dict[str, Any]:
        cfg, f = self.config, self.figures
        options = dict(cfg.backend_options)
        if cfg.clock == "realtime":
            options["realtime"] = True
        env = DeployedPunch(self, self.task_dict, cfg.backend, options)
        T = env.task
        duration = cfg.duration if cfg.duration is not None else T.t_end + cfg.hold_after
        self.wire.event("INFO", f"waiting up to {cfg.wait_policy:g} s for a policy node")
        if not self._wait_policy():
            self.wire.event("WARN", "no policy node: the robot will hold its CoM")
        from hoapstack.deploy.nodes.playback import TrajectoryPlayer  # joint-trajectory mode

        player = TrajectoryPlayer(self)
        if player.fetch():  # a policy node serves joint targets: play them, no controller
            return player.play(env)
        result: dict[str, Any] = {}
        stopped_by, stop_ms, fell = None, None, None
        self._t0_wall = time.monotonic()
        try:
            f.lifecycle = lifecycle_code(State.ACTIVE)
            self.wire.event("INFO", f"active ({cfg.backend}, clock {cfg.clock})")
            env.reset(options={"com_offset": 0.0})
            after: ComReference | None = None  # the hold after the task
            while env.t < duration - 1e-9:
                if after is None:
                    a = self._decide(env) if cfg.clock == "lockstep" else 0.0
                    _, _, terminated, truncated, _ = env.step([a])
                    if terminated or truncated:
                        result, after = env.result(), env.hold_here()
                        self.wire.event("INFO", f"task ended at t={env.t:.3f} s "
                                                f"({result['end_reason']}): holding")
                else:
                    env.hold_tick(after)
        except StopRun as stop:
            stopped_by = stop.reason
            stop_ms = self._controlled_stop(env, stop.reason)
        finally:
            wall = time.monotonic() - self._t0_wall
            robot = env.backend
            overruns = robot.late_tick_count() if isinstance(robot, Paced) else 0
            if robot is not None:
                fell = env.ended is not None
            env.close()
            f.lifecycle = lifecycle_code(State.FINALIZED)
            self.wire.event("INFO", "finalized")
        if not result and env.tick:
            result = env.result()
        p50, p99 = self.inbox.latency_us()
        rate = env.tick / wall if wall > 0 else 0.0
        return {
            "fell": fell, "ticks": env.tick, "t": env.t, "overruns": overruns,
            "tick_rate": rate, "rate_fraction": rate * TICK,
            "commands_received": self.inbox.received,
            "commands_rejected": sum(self.inbox.rejected.values()),
            "commands_rejected_by": dict(self.inbox.rejected),
            "estops_rejected_by": dict(self.inbox.estop_rejected),
            "stale_events": f.stale_events, "ball_momentum": result.get("ball_momentum"),
            "end_reason": result.get("end_reason"), "stopped_by": stopped_by,
            "estop_receipt_to_stop_ms": stop_ms,
            "ended_held": fell is False,
            "latency_us_p50": p50, "latency_us_p99": p99, "clock": cfg.clock,
            "backend": cfg.backend, "robot_id": self.wire.robot_id,
        }
