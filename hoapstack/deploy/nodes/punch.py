"""The robot node running the ball punch (:class:`~.scenario.DeployedPunch`, DART).

The robot node's hooks into PunchEnv: the start (realtime: ramp, settle, wait for the
policy, then ``take_over``; lockstep: PunchEnv's own start), the reference of each tick
(newest fresh command, or a decelerating hold when stale, fading back in on resume) and
the state published after it. Then the hold after the task and the stop.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from hoapstack.constants import TICK
from hoapstack.deploy.nodes.inbox import StopRequests
from hoapstack.deploy.nodes.playback import TrajectoryPlayer
from hoapstack.deploy.nodes.robot import RobotNode
from hoapstack.deploy.nodes.robot_wire import SAFE_HOLD, TRACKING, lifecycle_code
from hoapstack.deploy.nodes.scenario import DeployedPunch
from hoapstack.deploy.nodes.startup import StartUp, freeze_then_deactivate, ramp_to_stance
from hoapstack.hal.capabilities import Paced
from hoapstack.hal.lifecycle import State
from hoapstack.hal.types import SensorFrame
from hoapstack.runtime.blend import FadeIn, HoldBlend
from hoapstack.runtime.loop import Hook, StopLoop
from hoapstack.wholebody.references import PSI_DIR, ComReference


class PunchHooks:
    """The robot node's :class:`~.scenario.TickHook` for the ball punch."""

    def __init__(self, node: RobotNode):
        self.node = node
        self.decision: tuple[int, float | None] | None = None  # lockstep: tick, velocity
        self.hold: tuple[int, HoldBlend] | None = None  # set while the stream is stale
        self.fade: tuple[int, FadeIn] | None = None      # set while a resume fades in
        self.last_ref: ComReference | None = None
        self.stale = False  # the hold is a stale stream's (not the wait for the first command)

    # -- the start ------------------------------------------------------------------------
    def episode_hooks(self, env: DeployedPunch) -> list[Hook]:
        # ramp included: every tick is recorded, every controller tick's CoM reference
        # governed; commands and stops get in between ticks, and a stop asked ends the run
        # there (StopLoop); the e-stop guard holds this backend if the loop does not
        node = self.node
        node.guard.attach(env.robot)
        return [StopRequests(node.inbox), *node.loop_hooks(env.robot, env.ctrl)]

    def before_start(self, env: DeployedPunch) -> np.ndarray | None:
        node, cfg = self.node, self.node.config
        node.t0_wall = time.monotonic()
        if cfg.clock == "lockstep":
            node.phase("start", 0.0, "controller from the measured posture (PunchEnv's start)")
            return None
        start = StartUp(ramp=cfg.ramp, settle=cfg.settle, wait_policy=cfg.wait_policy)
        q = ramp_to_stance(env.tick_loop, start, lambda: bool(node.wire.policies.alive),
                           _nothing, lambda p: self._startup_phase(env, p))
        node.phase("start", _frame_t(env), "the controller takes over from the stance targets")
        return q

    def _startup_phase(self, env: DeployedPunch, name: str) -> None:
        node = self.node
        if name == "ready" and not node.wire.policies.alive:
            node.wire.event("WARN", "no policy node: the robot will hold its CoM")
        elif name != "ready":
            node.phase(name, _frame_t(env))

    # -- each tick ------------------------------------------------------------------------
    def before_tick(self, env: DeployedPunch, ref: ComReference | None) -> ComReference | None:
        """This tick's reference; the loop's reference governor (:meth:`RobotNode.loop_hooks`)
        then governs it."""
        node = self.node  # a stop asked has ended the run before this (StopRequests)
        if not env.in_decisions():
            return ref
        if node.config.clock == "lockstep":
            fresh = self.decision is not None and self.decision[1] is not None
        else:
            frame = env.robot.last_frame
            v = node.fresh_velocity(frame.t if frame is not None else env.t)
            fresh = v is not None
            if v is not None:
                ref = ComReference.along_psi(v)
        return self._fresh_or_hold(env, fresh, ref)

    def _fresh_or_hold(self, env: DeployedPunch, fresh: bool,
                       ref: ComReference | None) -> ComReference | None:
        node, k = self.node, env.ticks
        if fresh:
            if self.hold is not None:
                was_stale = self.stale
                self.hold, self.fade, self.stale = None, (k, FadeIn(node.config.blend)), False
                if was_stale:
                    node.phase("resume", _frame_t(env), "commands again: tracking the policy")
                else:
                    node.phase("task", _frame_t(env), "the first command: tracking the policy")
            if self.fade is not None and ref is not None and ref.mode == "velocity":
                k0, fade = self.fade
                if (k - k0) * TICK >= fade.duration:
                    self.fade = None
                else:
                    ref = fade.at((k - k0) * TICK, float(np.dot(ref.velocity, PSI_DIR)))
            self.last_ref = ref
            return ref
        if self.hold is None:
            self.hold = (k, self.blend_to_hold(env))
            started = node.watchdog.last is not None or node.config.clock == "lockstep"
            if started:
                self.stale = True
                node.figures.stale_events += 1
                node.phase("stale", _frame_t(env), f"no valid command for "
                           f"{node.config.stale_timeout:g} s: holding the CoM where it is",
                           "WARN")
        k0, blend = self.hold
        return blend.at((k - k0) * TICK)

    def blend_to_hold(self, env: DeployedPunch) -> HoldBlend:
        """A hold at the CoM estimate, decelerating from the velocity in force (governed)."""
        v0 = self.node.governor.velocity if self.last_ref is not None else np.zeros(2)
        return HoldBlend(env.ctrl.state.com[:2].copy(), v0, self.node.config.blend)

    def after_tick(self, env: DeployedPunch) -> None:
        node, f, tick = self.node, self.node.figures, env.ticks
        frame = env.robot.last_frame
        if frame is None:  # a tick always reads a frame first
            return
        node.forces.see(frame)
        f.health, f.link = int(frame.health), frame.link
        held = self.hold is not None or env.ctrl.tripped is not None
        f.mode = SAFE_HOLD if held else TRACKING
        if tick % node.every == 0 or env.decisions.is_decision(tick):
            s, t = env.ctrl.state, env.ctrl.time(frame)  # task time of this tick's frame
            node.wire.publish_state(t, tick, s.com, s.com_velocity, s.zmp, frame.q)
        if tick % 100 == 0:
            robot = env.robot
            node.progress(env.t, robot.ticks, robot.late_tick_count()
                          if isinstance(robot, Paced) else 0)


def _nothing(frame: SensorFrame) -> None:
    """The ramp's per-tick callback: the loop's hooks do what each tick needs."""


def _frame_t(env: DeployedPunch) -> float:
    frame = env.robot.last_frame
    return frame.t if frame is not None else 0.0


def run_punch(node: RobotNode) -> dict[str, Any]:
    """Run the ball punch on the node's backend: start, task, hold, stop; the summary."""
    cfg, f = node.config, node.figures
    options = dict(cfg.backend_options)
    if cfg.clock == "realtime":
        options["realtime"] = True
    hooks = PunchHooks(node)
    env = DeployedPunch(hooks, node.task_dict, cfg.backend, options)
    T = env.task
    duration = cfg.duration if cfg.duration is not None else T.t_end + cfg.hold_after
    if cfg.clock == "lockstep":  # PunchEnv's start: wait for the policy before activating
        node.wire.event("INFO", f"waiting up to {cfg.wait_policy:g} s for a policy node")
        if not node.wait_policy():
            node.wire.event("WARN", "no policy node: the robot will hold its CoM")
    player = TrajectoryPlayer(node)
    if node.wire.policies.alive and player.fetch():  # joint targets served: no controller
        return player.play(env)
    result: dict[str, Any] = {}
    stopped_by, fell = None, None
    estop_times: EstopTimes = _NO_ESTOP
    node.t0_wall = time.monotonic()
    try:
        f.lifecycle = lifecycle_code(State.ACTIVE)
        node.wire.event("INFO", f"active ({cfg.backend}, clock {cfg.clock})")
        env.reset(options={"com_offset": 0.0})
        after: tuple[int, HoldBlend] | None = None  # the hold after the task
        while env.t < duration - 1e-9:
            if after is None:
                a = 0.0
                if cfg.clock == "lockstep":
                    v = node.decide(env.ticks)
                    hooks.decision = (env.ticks, v)
                    a = 0.0 if v is None else v
                _, _, terminated, truncated, _ = env.step([a])
                if terminated or truncated:
                    result, after = env.result(), (env.ticks, hooks.blend_to_hold(env))
                    node.phase("hold", _frame_t(env), f"task ended ({result['end_reason']})")
            else:
                env.advance(after[1].at((env.ticks - after[0]) * TICK))
        _stop(node, env, hooks, "end of the task")
    except StopLoop as stop:
        stopped_by = stop.reason
        estop_times = _stop(node, env, hooks, stop.reason)
    finally:
        wall = time.monotonic() - node.t0_wall
        robot = env.backend
        overruns = robot.late_tick_count() if isinstance(robot, Paced) else 0
        robot_ticks = robot.ticks if robot is not None else 0
        if robot is not None:
            fell = env.ended is not None
        node.stop_recording()
        env.close()
        f.lifecycle = lifecycle_code(State.FINALIZED)
        node.wire.event("INFO", "finalized")
    if not result and env.ticks and env.started:
        result = env.result()
    return node.summary(
        fell=fell, ticks=env.ticks, t=env.t, robot_ticks=robot_ticks, wall=wall,
        overruns=overruns, task="punch", ball_momentum=result.get("ball_momentum"),
        end_reason=result.get("end_reason"), stopped_by=stopped_by,
        estop_receipt_to_stop_ms=estop_times[0], estop_notice_ms=estop_times[1],
        estop_stop_ticks=estop_times[2],
        ended_held=fell is False,
        **_com_bias(env))


EstopTimes = tuple[float | None, float | None, int | None]
_NO_ESTOP: EstopTimes = (None, None, None)


def _stop(node: RobotNode, env: DeployedPunch, hooks: PunchHooks,
          reason: str) -> EstopTimes:
    """The stop: an estop holds ``stop_hold`` and deactivates at once; the end of the task
    and a signal decelerate, hold ``stop_time``, freeze the targets ``held_time``, then
    deactivate. Before the controller took over, the ramp's targets are frozen. Returns the
    estop's receipt -> deactivated and receipt -> this call wall times [ms], and the robot's
    ticks from this call to deactivated (its own time: 1 ms each, however the machine
    keeps up); Nones without an estop."""
    cfg, robot = node.config, env.robot
    noticed, tick0 = time.monotonic(), robot.ticks
    if robot.state is not State.ACTIVE:  # a fault left it in ERROR (already safe)
        return _NO_ESTOP
    if reason == "estop":  # the joints held now; what follows writes the held targets
        node.guard.hold(robot)
    node.phase("stop", _frame_t(env), reason, "WARN" if reason != "end of the task" else "INFO")
    if env.started:
        estop = reason == "estop"
        blend = hooks.blend_to_hold(env)
        k0 = env.ticks
        for _ in range(max(1, round((cfg.stop_hold if estop else cfg.stop_time) / TICK))):
            env.plain_tick(blend.at((env.ticks - k0) * TICK))
            if robot.last_frame is not None:
                node.forces.see(robot.last_frame)
        if estop:
            robot.deactivate()
        else:
            node.phase("held", _frame_t(env), "frozen targets")
            freeze_then_deactivate(env.tick_loop, cfg.held_time, node.forces.see)
    else:
        freeze_then_deactivate(env.tick_loop, cfg.stop_hold, node.forces.see)
    node.forces.forget()
    received = node.inbox.estop_received_at
    stopped = time.monotonic()
    node.figures.lifecycle = lifecycle_code(State.INACTIVE)
    node.phase("done", _frame_t(env), f"deactivated ({reason})")
    if received is None:
        return _NO_ESTOP
    return (stopped - received) * 1e3, (noticed - received) * 1e3, robot.ticks - tick0


def _com_bias(env: DeployedPunch) -> dict[str, Any]:
    """The controller's CoM model-error estimate (:mod:`hoapstack.wholebody.com_bias`)."""
    controller = getattr(env, "controller", None)
    return controller.com_bias.summary() if controller is not None else {}
