"""Start-up and stop as on a real robot, one tick at a time, every hand-over bumpless.

Example (the robot node's loop; ``latest()`` is the newest valid policy command
[m/s] along psi, or None when there is none or it is stale)::

    from hoapstack.runtime.sequence import RobotSequence, SequenceConfig
    seq = RobotSequence(backend, SequenceConfig(posture="crouched"), on_event=log)
    seq.begin()                  # activate; ramp from the targets in force to the stance
    while not seq.done:
        seq.tick(latest())       # read, decide, write (clamped), step
        if shutdown_requested:
            seq.stop()           # decelerate, hold the last targets, deactivate

Phases (each change is a :class:`PhaseEvent`, passed to ``on_event`` and kept in
``events``):

- ``ramp``: servo targets from the targets in force (:func:`.ramp.targets_in_force`)
  to the calibration posture, minimum jerk, over ``ramp_time``;
- ``settle``: hold the stance targets for ``settle_time``;
- ``hold`` (event ``handover``): the whole-body controller takes over from the targets
  in force (:meth:`Controller.take_over`) and holds the CoM estimated then; it stays
  here until a command arrives (waiting for the policy node); :meth:`hold` re-anchors
  the hold at the current estimate;
- ``task``: the commands are the CoM velocity along psi, fading in (:class:`.blend.FadeIn`);
- ``stale`` (no command in a tick of ``task``): hold at the CoM estimate after a smooth
  deceleration (:class:`.blend.HoldBlend`); a command again: ``task`` (event ``resume``);
- ``stopping`` (:meth:`stop`): the same deceleration and hold for ``stop_time``;
- ``held``: the controller's last targets, frozen, for ``held_time``; then deactivate: ``done``;
- ``fault``: the controller's safety monitor tripped; its safe hold (frozen targets) is sent.

A command that is not a finite number within ``v_max`` is refused, counted in
``rejected`` and treated as no command: the robot holds.

A backend whose wire carries joint positions only (the HOAP-2's serial protocol) drops
the controller's feed-forward velocity q'. Its position servos then lag every moving
target: a PD servo k_p (q_t - q) + k_d (q'_ff - q') without q'_ff is
k_p (q_t - (k_d/k_p) q' - q) - k_d q', a lag of k_d/k_p (12.5 ms on the DART plant), and
the CoM overshoots what the controller commands. ``feed_forward_lead`` = k_d/k_p folds the
feed-forward into the targets sent, q_t + lead q' (no q'_ff): the same torque as with it.
The backend knows its lead (``hal.capabilities.feed_forward_lead``: a
:class:`~hoapstack.hal.capabilities.PositionOnly` backend's, else 0).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from hoapstack.calibration import load_calibration
from hoapstack.hal.backend import Backend
from hoapstack.hal.lifecycle import State
from hoapstack.hal.types import JointCommand, SensorFrame
from hoapstack.runtime.blend import FadeIn, HoldBlend, feed_forward
from hoapstack.runtime.loop import ControlStep, Hook, TickLoop
from hoapstack.runtime.ramp import Ramp, SequenceError, make_ramp, targets_in_force
from hoapstack.wholebody.controller import Controller, ControllerConfig
from hoapstack.wholebody.references import ComReference

__all__ = ["PhaseEvent", "RobotSequence", "SequenceConfig", "SequenceError"]

_CONTROLLED = ("hold", "task", "stale", "stopping")


@dataclass(frozen=True, slots=True)
class SequenceConfig:
    """The sequence's numbers ([s], [m/s], [rad/s]).

    Attributes:
        posture: calibration posture to ramp to (the stance).
        calibration: calibration file with the postures; the robot's default when None.
        ramp_time: duration of the start-up ramp.
        max_ramp_speed: largest target speed the ramp may use (else it is refused).
        settle_time: stance targets held before the controller takes over.
        blend_time: CoM reference blends (hold, stale, resume, stop).
        stop_time: decelerate and hold under the controller before freezing the targets.
        held_time: the frozen targets sent before deactivating.
        v_max: largest |command| accepted [m/s] (the task's action bound).
        feed_forward_lead: k_d/k_p of the robot's position servos [s], for a backend that
            drops the feed-forward velocity: targets sent as q_t + lead q' (module
            docstring); 0 (default) sends q' as the feed-forward.
        controller: the whole-body controller's gains.
    """

    posture: str = "crouched"
    calibration: str | None = None
    ramp_time: float = 3.0
    max_ramp_speed: float = 0.5
    settle_time: float = 0.5
    blend_time: float = 0.2
    stop_time: float = 0.5
    held_time: float = 0.2
    v_max: float = 0.2
    feed_forward_lead: float = 0.0
    controller: ControllerConfig = field(default_factory=ControllerConfig)

    def __post_init__(self) -> None:
        lead = self.feed_forward_lead
        if not (math.isfinite(lead) and 0.0 <= lead <= 0.1):
            raise SequenceError(f"feed_forward_lead must be 0..0.1 s (k_d/k_p of the servos), "
                                f"got {lead!r}")


@dataclass(frozen=True, slots=True)
class PhaseEvent:
    """A phase change: at frame time ``t`` [s], decided in the sequence's tick ``tick``."""

    t: float
    tick: int
    name: str       # handover, hold, task, stale, resume, stop, held, done, fault, ramp, settle
    phase: str      # the phase entered
    previous: str   # the phase left
    detail: str = ""


class RobotSequence:
    """The start-up/stop state machine on a configured backend (module docstring).

    Args:
        backend: a configured backend (INACTIVE, or ACTIVE with nothing written yet).
        config: the sequence's numbers.
        on_event: called with every :class:`PhaseEvent` (log it, publish it).
        controller: a fresh controller to hand over to, built now (default: the sequence
            builds it here). Building one loads the model and compiles the IK kernels,
            hundreds of ms on a cold process: a hardware loop cannot spend that in a tick.
        hooks: the tick loop's (:class:`~hoapstack.runtime.loop.Hook`: a recording tap,
            the GIL hand-over, a reference governor, whose ``reference`` every controlled
            tick's CoM reference passes through); each :class:`PhaseEvent` goes to their
            ``on_event`` too.
    """

    def __init__(self, backend: Backend, config: SequenceConfig = SequenceConfig(),
                 on_event: Callable[[PhaseEvent], None] | None = None,
                 controller: Controller | None = None, hooks: Sequence[Hook] = ()):
        self.backend, self.config, self.on_event = backend, config, on_event
        self.loop = TickLoop(backend, hooks)
        self._step: ControlStep | None = None  # how the controller ran this tick
        self._fresh = controller or Controller(backend.model, config.controller)
        self.phase = "idle"
        self.events: list[PhaseEvent] = []
        self.ticks = 0
        self.rejected = 0
        self.controller: Controller | None = None
        self.last: JointCommand | None = None  # the last applied command
        self._ramp: Ramp | None = None
        self._t_phase = 0.0
        self._blend: HoldBlend | FadeIn | None = None
        self._ref: ComReference | None = None
        self._stop_requested = False
        self._pending: str | None = None  # a hold() request for the next tick

    @property
    def done(self) -> bool:
        """The sequence has deactivated the backend."""
        return self.phase == "done"

    # -- requests ----------------------------------------------------------------
    def begin(self, q_to: np.ndarray | None = None) -> None:
        """Activate (if needed) and start the ramp from the targets in force.

        Args:
            q_to: the stance [rad], (21,); the calibration posture ``config.posture`` when None.
        """
        b, cfg = self.backend, self.config
        if self.phase != "idle":
            raise SequenceError(f"begin: the sequence is already in phase {self.phase!r}")
        if b.state is State.INACTIVE:
            b.activate()
        elif b.state is not State.ACTIVE:
            raise SequenceError(f"begin needs a configured backend, it is {b.state.name}")
        detail = "to the given stance" if q_to is not None else f"to {cfg.posture!r}"
        if q_to is None:
            q_to = load_calibration(b.joint_names, cfg.calibration).posture(cfg.posture)
        self._ramp = make_ramp(b.model, targets_in_force(b), q_to, cfg.ramp_time,
                               cfg.max_ramp_speed)
        self._enter(b.read(), "ramp", "ramp", detail)

    def hold(self) -> None:
        """Hold the CoM where it is now (after a smooth stop), until the next command."""
        self._require_controlled("hold")
        self._pending = "hold"

    def stop(self) -> None:
        """Decelerate, hold, freeze the targets and deactivate (over the next ticks)."""
        if self.phase in ("idle", "done"):
            return
        self._stop_requested = True

    # -- the tick ----------------------------------------------------------------
    def tick(self, command: float | None = None) -> JointCommand:
        """One tick: read, decide, write (the HAL clamps), step; returns the applied command.

        Args:
            command: the policy's CoM velocity [m/s] along psi, or None (none, or stale).
        """
        if self.phase in ("idle", "done"):
            raise SequenceError(f"tick: the sequence is {self.phase} (call begin first)")
        b, loop = self.backend, self.loop
        loop.between()
        frame = loop.read()
        a = self._accept(command)
        self._step = None
        out = self._decide(frame, a)
        self.last = loop.write(frame, self._folded(out), self._step)
        self.ticks += 1
        if self.phase == "held" and frame.t - self._t_phase >= self.config.held_time:
            b.deactivate()
            self._enter(frame, "done", "done")
        return self.last

    # -- internals ---------------------------------------------------------------
    def _accept(self, command: float | None) -> float | None:
        """A valid command, or None (refused ones counted)."""
        if command is None:
            return None
        try:
            a = float(command)
        except (TypeError, ValueError):
            a = math.nan
        if not (math.isfinite(a) and abs(a) <= self.config.v_max):
            self.rejected += 1
            return None
        return a

    def _decide(self, frame: SensorFrame, a: float | None) -> JointCommand:
        cfg, tau = self.config, frame.t - self._t_phase
        if self.phase == "ramp":
            ramp = self._require_ramp()
            if tau >= ramp.duration:
                self._enter(frame, "settle", "settle")
            else:
                q, dq = ramp.at(tau)
                return JointCommand(q, dq)
        if self.phase == "settle":
            q_stance = self._require_ramp().q_to
            if frame.t - self._t_phase < cfg.settle_time:
                return JointCommand(q_stance)
            return self._handover(frame)
        if self.phase == "fault" and self._stop_requested:
            self._enter(frame, "held", "held", "after a fault")
        if self.phase in ("held", "fault"):
            return self._frozen()
        return self._controlled(frame, a, tau)

    def _handover(self, frame: SensorFrame) -> JointCommand:
        """The controller's first tick from the targets in force (the last applied ones)."""
        c = self.controller = self._fresh
        q_in_force = self.last.q_target if self.last is not None else targets_in_force(
            self.backend)
        self._step = self.loop.control(c, frame, None, q_in_force)
        command = self._step.command
        self._ref = c.start.hold if c.start is not None else None
        self._blend = None
        self._enter(frame, "hold", "handover")
        return command

    def _controlled(self, frame: SensorFrame, a: float | None, tau: float) -> JointCommand:
        """hold / task / stale / stopping: pick the phase and the reference, tick the controller."""
        c, cfg = self._require_controller(), self.config
        if self._stop_requested and self.phase != "stopping":
            self._to_hold(frame, "stopping", "stop")
        elif self._pending == "hold":
            self._to_hold(frame, "hold", "hold")
        elif self.phase == "task" and a is None:
            self._to_hold(frame, "stale", "stale")
        elif self.phase in ("hold", "stale") and a is not None:
            self._blend = FadeIn(cfg.blend_time)
            self._enter(frame, "task", "task" if self.phase == "hold" else "resume")
        elif self.phase == "stopping" and tau >= cfg.stop_time:
            self._enter(frame, "held", "held")
            return self._frozen()
        self._pending = None
        tau = frame.t - self._t_phase
        if isinstance(self._blend, FadeIn):
            self._ref = self._blend.at(tau, a if a is not None else 0.0)
        elif isinstance(self._blend, HoldBlend):
            self._ref = self._blend.at(tau)
        self._step = self.loop.control(c, frame, self._ref)
        self._ref = self._step.reference  # as tracked (governed): a hold starts from it
        command = self._step.command
        if c.tripped is not None:
            self._enter(frame, "fault", "fault", c.tripped)
        return command

    def _to_hold(self, frame: SensorFrame, phase: str, name: str) -> None:
        """Hold at the CoM estimate, decelerating from the reference's velocity."""
        c = self._require_controller()
        v0 = feed_forward(self._ref) if self._ref is not None else np.zeros(2)
        self._blend = HoldBlend(c.state.com[:2].copy(), v0, self.config.blend_time)
        self._enter(frame, phase, name)

    def _folded(self, command: JointCommand) -> JointCommand:
        """The command to send: the feed-forward folded into the targets when the backend
        drops it (``feed_forward_lead`` > 0), else as it is."""
        lead = self.config.feed_forward_lead
        if lead <= 0.0 or command.dq_ff is None:
            return command
        return JointCommand(np.asarray(command.q_target) + lead * np.asarray(command.dq_ff))

    def _frozen(self) -> JointCommand:
        """The last applied targets, no feed-forward velocity."""
        if self.last is None:
            return self.backend.hold_command()
        return JointCommand(np.array(self.last.q_target))

    def _enter(self, frame: SensorFrame, phase: str, name: str, detail: str = "") -> None:
        event = PhaseEvent(frame.t, self.ticks, name, phase, self.phase, detail)
        self.phase, self._t_phase = phase, frame.t
        self.events.append(event)
        if self.on_event is not None:
            self.on_event(event)
        self.loop.event(event)

    def _require_ramp(self) -> Ramp:
        if self._ramp is None:
            raise SequenceError("the sequence has no ramp: call begin first")
        return self._ramp

    def _require_controller(self) -> Controller:
        if self.controller is None:
            raise SequenceError("the whole-body controller has not taken over yet")
        return self.controller

    def _require_controlled(self, request: str) -> None:
        if self.phase not in _CONTROLLED:
            raise SequenceError(f"{request}: only under the controller (phases "
                                f"{', '.join(_CONTROLLED)}), now {self.phase!r}")
