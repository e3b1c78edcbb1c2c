"""The robot node's no-ball task on :class:`~hoapstack.runtime.sequence.RobotSequence`.

A robot without a ball in it (the serial ``hoap2``, or ``--task no-ball`` in simulation)
runs what the learned task asks of the CoM: the sequence ramps to the stance, settles and
hands over to the controller (``take_over``), which holds; once a policy node is there
(bounded wait) the task clock starts at 0: hold until ``t_start``, the policy's CoM velocity
along psi every 50 ms until ``t_end``, hold ``hold_after``, then the sequence's stop
(decelerate, hold, freeze, deactivate). No punch: the arm holds the fist.

With ``punch=True`` (``deploy --task punch`` on a robot without a simulated ball, the
paper's hardware experiment: a toy car in front of the real robot) the fist strikes as in
the learned task, the controller running its punch (the learned file's ``punch``) on its
own clock. That clock starts at the take-over, so the node waits for a policy node before
it switches the servos on and the task clock starts at the take-over too: the fist then
strikes at the learned task's times (t_a after the task clock's 0), and a recording replays
exactly (the punch is in the recorded controller configuration). What the fist hit is
measured outside (the emulator: ``hoapstack emulate --target car --report FILE``).

There is no ground truth: ``fell`` comes from the fall detector on what the robot senses
(sole load below 10 % of the weight for 50 ms, the torso below 70 % of its start height by
the joint angles) and the controller's safety monitor; ``ball_momentum`` is None.

A fault of the backend mid-run (:class:`~hoapstack.hal.exceptions.HalError`: the serial link
lost, a write that timed out, a device fault) ends the run: the backend is then in its error
state, which holds or damps the robot (the device's own watchdog too), and the node finishes
as after a stop: a ``fault`` phase (ERROR), the recording closed, the summary with ``fault``
(the reason) and ``end_reason`` "fault: ...".
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

from hoapstack.constants import TICK
from hoapstack.deploy.nodes.robot import RobotNode
from hoapstack.deploy.nodes.robot_wire import IDLE, SAFE_HOLD, TRACKING, lifecycle_code
from hoapstack.deploy.nodes.startup import freeze_then_deactivate
from hoapstack.hal.capabilities import Paced, feed_forward_lead
from hoapstack.hal.exceptions import HalError
from hoapstack.hal.lifecycle import State
from hoapstack.hal.registry import make_backend
from hoapstack.model import Hoap2Model
from hoapstack.runtime.decisions import DecisionClock
from hoapstack.runtime.falls import FallDetector, run_criteria
from hoapstack.runtime.loop import TickLoop
from hoapstack.runtime.sequence import PhaseEvent, RobotSequence, SequenceConfig
from hoapstack.wholebody.controller import Controller

# sequence event -> the node's hand-over name (force steps) or phase name
_NAMES = {"handover": "start", "stale": "stale", "resume": "resume", "stop": "stop"}


def run_no_ball(node: RobotNode, punch: bool = False) -> dict[str, Any]:
    """Run the no-ball task on the node's backend, with the fist's punch if ``punch``; the
    summary (``ball_momentum`` None: nothing on this robot measures what the fist hit)."""
    cfg, f = node.config, node.figures
    T = node.task_dict["task"]
    clock = DecisionClock.of(T)
    duration = cfg.duration if cfg.duration is not None else T["t_end"] + cfg.hold_after
    options: dict[str, Any] = dict(cfg.backend_options)
    if cfg.clock == "realtime":
        options["realtime"] = True
    model = Hoap2Model()
    robot = make_backend(cfg.backend, model, **options)
    seq_cfg = SequenceConfig(ramp_time=cfg.ramp, settle_time=cfg.settle, blend_time=cfg.blend,
                             stop_time=cfg.stop_time, held_time=cfg.held_time,
                             v_max=float(T["v_max"]),
                             feed_forward_lead=feed_forward_lead(robot))
    if punch:  # the learned task's fist stroke, timed from the take-over
        from hoapstack.learning.task import env_options

        seq_cfg = replace(seq_cfg, controller=replace(
            seq_cfg.controller, punch=env_options(node.task_dict)["punch"]))
    state: dict[str, Any] = {"k0": None, "t0": None, "fell": None, "falls": None, "stop": None}

    def on_event(ev: PhaseEvent) -> None:
        t = ev.t
        name = _NAMES.get(ev.name, ev.phase)
        if ev.name == "stale":
            f.stale_events += 1
        level = "WARN" if ev.name in ("stale", "fault") else "INFO"
        node.phase(name, t, ev.detail or f"{ev.previous} -> {ev.phase}", level)
        if ev.name == "handover":
            state["falls"] = FallDetector(run_criteria(model), model, first=robot.last_frame)
            if punch:  # the task clock and the punch's start together, at the take-over
                state["k0"], state["t0"] = ev.tick, ev.t
                node.phase("task", ev.t, "the task clock and the punch start")
        if ev.name == "done":
            node.forces.forget()

    stopped_by, stop_ms, a, fault, active = None, None, None, None, False
    # built here rather than by the sequence, so that the recording has it from the start
    controller = Controller(model, seq_cfg.controller)
    seq: RobotSequence | None = None
    node.t0_wall = time.monotonic()
    try:
        if punch:
            node.wire.event("INFO", f"waiting up to {cfg.wait_policy:g} s for a policy node "
                                    "before the punch")
            if not node.wait_policy():
                node.wire.event("WARN", "no policy node: the robot will punch with its CoM "
                                        "held")
        robot.configure()
        node.guard.attach(robot)
        # ramp included: every tick is recorded, every controller tick's CoM reference
        # governed; commands and stops get in between ticks (node.loop_hooks)
        seq = RobotSequence(robot, seq_cfg, on_event=on_event, controller=controller,
                            hooks=node.loop_hooks(robot, controller))
        node.t0_wall = time.monotonic()  # the rate is the loop's, not the recorder's start
        f.lifecycle = lifecycle_code(State.ACTIVE)
        task = "punch, nothing sensed of the target" if punch else "no-ball task"
        node.wire.event("INFO", f"active ({cfg.backend}, clock {cfg.clock}, {task})")
        seq.begin()
        active = True  # a fault from here on ends the run with a summary
        waited: float | None = None
        while not seq.done:
            reason = node.inbox.stop_reason()
            if reason is not None and state["stop"] is None:
                state["stop"], stopped_by = reason, reason
                if reason == "estop":  # held now, not the graceful stop's 0.7 s
                    estop_stop(node, seq.loop, _t(robot))
                    break
                seq.stop()
            k0 = state["k0"]
            if k0 is None and seq.phase == "hold":  # the controller holds: wait for a policy
                waited = time.monotonic() if waited is None else waited
                if node.wire.policies.alive or time.monotonic() - waited > cfg.wait_policy:
                    if not node.wire.policies.alive:
                        node.wire.event("WARN", "no policy node: the robot will hold its CoM")
                    state["k0"] = k0 = seq.ticks
                    state["t0"] = _t(robot)
                    node.phase("task", _t(robot), "the task clock starts")
            k = seq.ticks - k0 if k0 is not None else -1
            if not (clock.in_window(k) and state["stop"] is None):
                a = None
            elif cfg.clock == "lockstep":  # held for the decision interval
                if clock.is_decision(k):
                    a = node.decide(k)
            else:
                a = node.fresh_velocity(_t(robot))
            if k == clock.end and seq.phase in ("task", "stale", "hold"):
                seq.hold()
            if k >= round(duration / TICK) and state["stop"] is None:
                state["stop"] = "end"
                seq.stop()
            seq.tick(a)
            _after(node, seq, robot, state, max(k + 1, 0), clock)
        received = node.inbox.estop_received_at
        stop_ms = None if received is None else (time.monotonic() - received) * 1e3
    except HalError as err:  # the backend is in its error state: it holds or damps
        if not active:  # no robot to report on (configure failed): the error says it all
            raise
        fault = str(err)
        node.phase("fault", _t(robot), f"{type(err).__name__}: {fault}", "ERROR")
    finally:
        wall = time.monotonic() - node.t0_wall
        overruns = robot.late_tick_count() if isinstance(robot, Paced) else 0
        robot_ticks, t_last = robot.ticks, _t(robot)
        node.stop_recording()
        robot.close()
        f.lifecycle = lifecycle_code(State.FINALIZED)
        node.wire.event("INFO", "finalized")
    assert seq is not None  # built before the first tick; a failed configure raised
    k_task = seq.ticks - state["k0"] if state["k0"] is not None else 0
    # the task's length by the frames' stamps (the robot's clock), not by ticks counted
    t_task = t_last - state["t0"] if state["t0"] is not None else 0.0
    fell = state["fell"] if state["falls"] is not None else None
    end_reason = (f"fault: {fault}" if fault is not None
                  else fell or ("time" if state["stop"] == "end" else stopped_by))
    return node.summary(
        fell=fell is not None if state["falls"] is not None else None, fall_reason=fell,
        ticks=k_task, t=round(t_task, 6), robot_ticks=robot_ticks, wall=wall, overruns=overruns,
        task="punch" if punch else "no-ball", ball_momentum=None, end_reason=end_reason,
        stopped_by=stopped_by, estop_receipt_to_stop_ms=stop_ms, fault=fault,
        ended_held=fault is None and fell is None and (seq.done or stopped_by == "estop"),
        commands_refused=seq.rejected,
        **controller.com_bias.summary())


def estop_stop(node: RobotNode, loop: TickLoop, t: float) -> None:
    """The e-stop's safe state (the sequence's own stop decelerates for 0.7 s): the joints
    held now (:meth:`~hoapstack.deploy.estop_guard.EStopGuard.hold`), ``stop_hold`` of held
    ticks through ``loop``, deactivate; phases ``stop`` and ``done`` at robot time ``t``
    [s]."""
    backend = loop.backend
    node.guard.hold(backend)
    node.phase("stop", t, "estop", "WARN")
    if backend.state is State.ACTIVE:
        freeze_then_deactivate(loop, node.config.stop_hold, node.forces.see)
    node.forces.forget()
    node.figures.lifecycle = lifecycle_code(State.INACTIVE)
    frame = backend.last_frame
    node.phase("done", frame.t if frame is not None else t, "deactivated (estop)")


def _t(robot) -> float:
    frame = robot.last_frame
    return frame.t if frame is not None else 0.0


def _after(node: RobotNode, seq: RobotSequence, robot, state: dict, k: int,
           clock: DecisionClock) -> None:
    """After a tick: falls, force steps, status figures, the state at the state rate."""
    frame, f = robot.last_frame, node.figures
    if frame is None:
        return
    node.forces.see(frame)
    f.health, f.link = int(frame.health), frame.link
    c = seq.controller
    if state["falls"] is not None and state["fell"] is None and seq.phase != "done":
        state["fell"] = state["falls"].see(frame, c.tripped if c is not None else None)
    f.mode = {"task": TRACKING, "stale": SAFE_HOLD, "fault": SAFE_HOLD}.get(seq.phase, IDLE)
    if seq.done:
        f.lifecycle = lifecycle_code(State.INACTIVE)
    if c is None or c.start is None or seq.phase in ("held", "done"):
        return  # no CoM estimate before the hand-over; the frozen targets after it
    started = state["k0"] is not None
    task_k = k if started else 0  # before the task clock: tick 0, no decision answered
    decision = started and clock.is_decision(task_k)
    if (seq.ticks if not started else task_k) % node.every == 0 or decision:
        s = c.state
        node.wire.publish_state(task_k * TICK, task_k, s.com, s.com_velocity, s.zmp, frame.q)
    if seq.ticks % 100 == 0:
        node.progress(task_k * TICK, robot.ticks,
                      robot.late_tick_count() if isinstance(robot, Paced) else 0)
