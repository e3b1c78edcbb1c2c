"""The ball-punching task as a Gymnasium environment (Matsubara et al. 2008, sec. 5).

Each episode builds a fresh backend through the registry
(:func:`~hoapstack.hal.registry.make_backend`; DART by default: 0.2 ms physics, 1 ms
ticks; any backend that can hold a ball, :class:`~hoapstack.hal.capabilities.HasBall`,
and reports ground truth) and a fresh whole-body controller
(:class:`~hoapstack.wholebody.controller.Controller`, nominal model, the punch
enabled), lock-stepped. Time t [s] is the simulated time since the reset.

- Settle, t in [0, t_start): the controller holds the CoM at its start plus
  ``com_offset`` along the psi line (position mode): the episode's initial CoM.
- Decisions, t in [t_start, t_end): every 50 ms the action a [m/s] becomes the
  CoM velocity reference along psi = pi/3 (x' = sin(psi) a, y' = cos(psi) a),
  held for the 50 ticks.
- Observation x = (CoM x [m], t [s]): the controller's own CoM estimate from
  joint angles (feet flat, soles' midpoint at x = 0), what the robot would know.

Reward (the paper's combination is garbled; this one serves its purposes). With
s(t) = |v_b,xy(t)|^2 the ball's squared horizontal speed [m^2/s^2] and S(t) its
running maximum, a decision interval pays

.. math::

    c = k \\sum_{ticks} g(t)\\,(S(t) - S(t - 1\\,\\mathrm{ms})), \\qquad
    g(t) = +1 \\text{ if } t_a - m \\le t \\le t_a + 1/(4f) + m, \\; -1 \\text{ otherwise}

i.e. speed given to the ball while the fist's stroke goes out (from the punch
start t_a to the stroke's peak a quarter period later, margin m) pays, speed given
at any other time costs: a lunge or fall onto the ball after the stroke, which
ignores the punch's timing, is punished, and the sign splits the rewards as the
paper's bias t_b does. An episode struck in time returns k S(T). (t_b, the
impact of the CoM-still punch, lies inside the window; a CoM further forward
meets the ball earlier in the stroke, one further back later.)

The ball's momentum m_b sqrt(S(T)) is what learning is judged by. Only the speed
the fist gives counts: S is updated on ticks with fist-ball contact and the tick
after, and only horizontally (a ball rolling off its stand's edge gains speed,
vertical and horizontal, that no punch gave it).

Termination (reward ``fall_penalty`` = -5, ``fell`` in the info; the criteria are
:class:`~hoapstack.runtime.falls.FallCriteria`): both feet off the
ground (every sole sensor below 0.5 N for 5 ticks), the true CoM outside the
support polygon (tipping over an edge), the torso lower than
``min_torso_height`` or tilted more than ``max_tilt``, the controller's safety
monitor tripping (ZMP at the polygon edge, feet unloading, CoM run away), or the
simulation diverging. Truncation at ``t_end``, unless the robot cannot stop there:
if the capture point xi = c + c'/omega (omega = sqrt(g / c_z), the linear inverted
pendulum's; c' from the true CoM over the last 10 ms) lies outside the support
polygon, a robot that cannot step will fall, and the episode ends terminated with
the penalty (a policy that punches by throwing itself forward just before the end
must not look like one that stays up).

Named tasks (the decision window, the punch, the ball's stance) are the presets of
:mod:`.presets`: ``default``, ``short`` (the tests') and ``paper`` (the paper's 4 s task).

Model errors (``model_error``, the paper's section 6, :mod:`hoapstack.model_errors`): the
controller's model is wrong, the robot nominal; plant errors the other way round (the
backend option ``plant_error``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, replace

import gymnasium as gym
import numpy as np

from hoapstack.constants import TICK
from hoapstack.hal.backend import Backend
from hoapstack.hal.capabilities import HasBall, MissingCapability, require, require_class
from hoapstack.hal.exceptions import HalError
from hoapstack.hal.registry import backend_class, make_backend, make_config
from hoapstack.learning.task_config import (  # noqa: F401  (re-exported: the task's API)
    BALL_STANCES,
    TASK_PUNCH,
    TaskConfig,
    TaskError,
    check_zmp_feedback,
    env_options,
    evaluation_spec,
    punch_spec,
    training_options,
    training_step,
)
from hoapstack.model import Hoap2Model
from hoapstack.model_errors import describe
from hoapstack.runtime.ball import BallSpeed
from hoapstack.runtime.falls import FallCriteria, FallDetector
from hoapstack.runtime.loop import Hook, TickLoop
from hoapstack.wholebody.controller import Controller, ControllerConfig
from hoapstack.wholebody.punch import PunchParams
from hoapstack.wholebody.references import PSI_DIR, ComReference
from hoapstack.wholebody.stance import still_stance


def fall_criteria(task: TaskConfig) -> FallCriteria:
    """The task's falls: every sole sensor below 0.5 N for 5 ticks, the true CoM outside the
    support polygon, the torso below ``min_torso_height`` or tilted beyond ``max_tilt``;
    the capture point over the last 10 ms at the end."""
    return FallCriteria(unloaded_ticks=5, min_each_sole_force=0.5, com_in_polygon=True,
                        min_torso_height=task.min_torso_height, max_tilt=task.max_tilt,
                        history=11)


class PunchEnv(gym.Env):
    """The punching task (see the module docstring).

    Args:
        model_error: the controller's model error (:mod:`hoapstack.model_errors`);
            "nominal": none (a ``plant_error`` is among ``backend_options``).
        task: the task's numbers.
        punch: the fist trajectory (default :data:`TASK_PUNCH`).
        controller: controller options (its ``punch`` is replaced by ``punch``).
        backend: a registered backend name that can hold a ball (:class:`HasBall`).
        backend_options: its config fields (checked here, before any episode).

    Raises:
        MissingCapability: the backend cannot hold a ball.
        HalError: an option the backend does not have, or a value it refuses.
    """

    metadata = {"render_modes": []}

    def __init__(self, model_error: object = "nominal", task: TaskConfig | None = None,
                 punch: PunchParams | None = None, controller: ControllerConfig | None = None,
                 backend: str = "dart", backend_options: dict | None = None):
        self.task = task or TaskConfig()
        self.punch = punch or TASK_PUNCH
        self.model_error = model_error
        base = controller or ControllerConfig()
        self.controller_config = replace(base, punch=self.punch)
        self.model = Hoap2Model()  # the robot's: the plant, the ball, the fall criteria
        self.controller_model = (self.model if model_error in ("nominal", None, ())
                                 else Hoap2Model(error=model_error))
        self.ball_position = self._place_ball()
        self.backend_name = backend
        ball = require_class(backend_class(backend), HasBall, backend, "hold a ball")
        fields = dict(backend_options or {})
        self.backend_fields = fields | ball.ball_fields(self.ball_position, self.task.ball_radius)
        make_config(backend, **self.backend_fields)  # a bad option fails now, not per episode
        self.ball_mass = math.nan
        T = self.task
        self.t_b = self._impact_time()
        P, m = self.punch, self.task.window_margin
        self._window = (P.t_a - m, P.t_a + 0.25 / P.frequency + m)
        self.observation_space = gym.spaces.Box(np.array([-0.2, 0.0]),
                                                np.array([0.2, T.t_end + 1.0]), dtype=np.float64)
        self.action_space = gym.spaces.Box(-T.v_max, T.v_max, shape=(1,), dtype=np.float64)
        self.backend: Backend | None = None
        self._q_in_force: np.ndarray | None = None
        self.loop: TickLoop | None = None  # each episode's tick loop, on its backend
        self.hook_factories: list[Callable[[PunchEnv], Hook]] = []
        """Called with the env at each reset, once its backend and controller exist: the
        episode's hooks (e.g. a recording tap), in order, after :meth:`episode_hooks`'s."""

    # -- setup ----------------------------------------------------------------------
    def _place_ball(self) -> tuple[float, float, float]:
        """Ball centre [m], world: the fist's planned contact point (torso frame) plus one
        radius along torso x, through the torso of the crouched start or of the still
        robot's stance at the contact (``ball_stance``)."""
        from hoapstack.calibration import load_calibration
        q0 = load_calibration(self.model.joint_names).posture("crouched")
        base = self.model.standing_base(q0)
        self.polygon = self.model.support_polygon(q0, base)[:, :2]  # world, fixed feet
        r = self.task.ball_radius
        y, z = self.punch.pre_punch[1], self.punch.pre_punch[2]
        contact = np.array([self.punch.contact_x(self.task.contact_fraction), y, z])
        if self.task.ball_stance == "contact":  # the robot's own model: the ball is real
            base = self.model.standing_base(still_stance(self.model, q0, contact))
        centre = base.rotation @ (contact + [r, 0.0, 0.0]) + base.translation
        return (float(centre[0]), float(centre[1]), float(centre[2]))

    def _impact_time(self) -> float:
        """Planned impact t_b [s]: when the fist target reaches the contact point."""
        P = self.punch
        phase = math.asin(min(1.0, self.task.contact_fraction))
        return P.t_a + phase / (2.0 * math.pi * P.frequency)

    def task_dict(self) -> dict:
        """The task's parameters (JSON-able), for learned.npz."""
        pe = self.backend_fields.get("plant_error", "nominal")
        return {"task": asdict(self.task), "punch": asdict(self.punch), "t_b": self.t_b,
                "controller": {"zmp_feedback": self.controller_config.zmp_feedback,
                               "zmp_gain": self.controller_config.zmp_gain},
                "reward_window": list(self._window),
                "ball_position": list(self.ball_position), "psi_dir": PSI_DIR.tolist(),
                "model_error": describe(self.model_error), "plant_error": describe(pe),
                "tick": TICK, "physics_dt": self._physics_dt()}

    def _physics_dt(self) -> float | None:
        """The physics step the backend integrates with [s] (None: not a simulator)."""
        config: object = (make_config(self.backend_name, **self.backend_fields)
                          if self.backend is None  # not built yet: what it will use
                          else getattr(self.backend, "config", None))
        step = getattr(config, "step", None)
        return float(step) if isinstance(step, float) else None

    # -- gymnasium --------------------------------------------------------------------
    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        options = options or {}
        T = self.task
        offset = options.get("com_offset")
        if offset is None:
            offset = self.np_random.uniform(-T.init_spread, T.init_spread) if T.init_spread else 0.0
        self.close()
        self.backend = make_backend(self.backend_name, self.model, **self.backend_fields)
        self.backend.configure()
        self.backend.activate()
        self.ball_mass = require(self.backend, HasBall, "hold a ball").ball_mass()
        self.controller = Controller(self.controller_model, self.controller_config)
        self._record = bool(options.get("record", False))
        self._trace: dict[str, list] = {"t": [], "com": [], "q": [], "q_target": [],
                                         "com_x": []}
        self._k = 0
        self.ball = BallSpeed()  # the speed the fist gave the ball (the reward's S)
        self._impact_t: float | None = None  # first fist-ball contact [s]
        self._falls = FallDetector(fall_criteria(T), self.model, polygon=self.polygon)
        self._ended: str | None = None
        self._offset = float(offset)
        self.loop = TickLoop(self.backend, [*self.episode_hooks(),
                                            *(make(self) for make in self.hook_factories)])
        self._q_in_force = self.before_start()
        self._tick(None)  # the first tick fixes the controller's origin
        target = self.controller.com_origin[:2] + self._offset * PSI_DIR
        hold = ComReference.hold(target)
        while self._k * TICK < T.t_start - 1e-9 and self._ended is None:
            self._tick(hold)
        return self._obs(), {}

    def step(self, action):
        T = self.task
        a = float(np.clip(np.asarray(action, dtype=float).reshape(-1)[0], -T.v_max, T.v_max))
        ref = ComReference.along_psi(a)
        reward = 0.0
        n = int(round(T.decision_dt / TICK))
        for _ in range(n):
            if self._ended is not None or self._k * TICK >= T.t_end - 1e-9:
                break
            reward += self._tick(ref)
        if self._ended is None and self._k * TICK >= T.t_end - 1e-9:
            self._check_capture_point()
        terminated = self._ended is not None
        truncated = not terminated and self._k * TICK >= T.t_end - 1e-9
        if terminated:
            reward += T.fall_penalty
        info = {}
        if terminated or truncated:
            info = self._final_info()
        return self._obs(), float(reward), terminated, truncated, info

    def close(self):
        if self.backend is not None:
            self.backend.close()
            self.backend = None

    # -- hooks: a node that runs the episode tick by tick overrides these ---------------
    def episode_hooks(self) -> list[Hook]:
        """The episode's tick-loop hooks (:class:`~hoapstack.runtime.loop.Hook`), asked at
        each reset once the backend and controller exist (default: none)."""
        return []

    def before_start(self) -> np.ndarray | None:
        """After ``activate``, before the controller's first tick (e.g. a start-up ramp):
        the servo targets in force [rad], (21,), for :meth:`Controller.take_over`, or None
        (the default) to start from the measured posture."""
        return None

    def before_tick(self, ref: ComReference | None) -> ComReference | None:
        """The reference to use for the next tick (default: the task's ``ref``)."""
        return ref

    def after_tick(self) -> None:
        """Called after each tick (default: nothing)."""

    def advance(self, ref: ComReference | None) -> float:
        """One tick outside :meth:`step` (through the hooks), e.g. a hold after the task."""
        return self._tick(ref)

    @property
    def ticks(self) -> int:
        """Ticks since the reset; the next observation's time is ``ticks * TICK`` [s]."""
        return int(self._k)

    @property
    def ended(self) -> str | None:
        """Why the episode terminated (a fall), or None."""
        return self._ended

    def final_info(self) -> dict:
        """The episode's info so far (``momentum``, ``fell``, ``end_reason``, ...)."""
        return self._final_info()

    # -- internals ---------------------------------------------------------------------
    def _obs(self) -> np.ndarray:
        x = float(np.clip(self.controller.state.com[0], -0.2, 0.2))
        return np.array([x, self._k * TICK])

    def _tick(self, ref: ComReference | None) -> float:
        """One 1 ms tick through the hooks; returns its reward share (before k)."""
        if self.loop is not None:
            self.loop.between()  # the loop's before_tick hooks (may raise StopLoop)
        reward = self._tick_task(self.before_tick(ref))
        self.after_tick()
        return reward

    def _tick_task(self, ref: ComReference | None) -> float:
        loop, T = self.loop, self.task
        if loop is None or self.backend is None:
            raise HalError("PunchEnv.step before reset: no backend")
        try:
            frame = loop.read()
            q_in_force = self._q_in_force if self._k == 0 else None
            step = loop.control(self.controller, frame, ref, q_in_force)
            applied = loop.write(frame, step.command, step)
        except HalError as err:
            self._ended = f"simulation: {err}"
            self._k += 1
            return 0.0
        t = self._k * TICK
        self._k += 1
        truth = frame.truth
        if truth is None:
            raise MissingCapability(f"backend {self.backend_name!r} reports no ground truth "
                                    "(SensorFrame.truth), which the punching task needs")
        if self._record:
            self._trace["t"].append(t)
            self._trace["com"].append(truth.com)
            self._trace["q"].append(frame.q)
            self._trace["q_target"].append(applied.q_target)
            self._trace["com_x"].append(self.controller.state.com[0])
        self._check_fall(frame)
        gain = self.ball.see(truth)
        if self.ball.touching and self._impact_t is None:  # this tick's contact, the first
            self._impact_t = t
        if gain == 0.0:
            return 0.0
        weight = 1.0 if self._window[0] <= t <= self._window[1] else -1.0
        return T.reward_scale * weight * gain

    def _check_fall(self, frame) -> None:
        if self._ended is None:
            self._ended = self._falls.see(frame, self.controller.tripped)

    def capture_point(self) -> np.ndarray:
        """xi = c + c' / omega [m] (x, y) of the true CoM, c' over the last 10 ms."""
        return self._falls.capture_point()

    def _check_capture_point(self) -> None:
        self._ended = self._falls.cannot_stop()

    def _final_info(self) -> dict:
        info = {"momentum": self.ball.momentum(self.ball_mass),
                "ball_speed": self.ball.speed, "fell": self._ended is not None,
                "end_reason": self._ended or "time", "com_offset": self._offset,
                "impact_t": self._impact_t,
                "task": self.task_dict()}
        if self._record:
            tr = self._trace
            info["trace"] = {"t": np.array(tr["t"]), "com": np.array(tr["com"]),
                             "q": np.array(tr["q"]), "q_target": np.array(tr["q_target"]),
                             "com_x": np.array(tr["com_x"]),
                             "joint_names": list(self.model.joint_names)}
        return info
