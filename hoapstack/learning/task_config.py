"""The punching task's settings: its numbers, its presets' environments, their checks.

:class:`TaskConfig` holds the task's numbers; :func:`punch_spec` makes the training
environment of a preset (:mod:`.presets`) and :func:`env_options` rebuilds the task of a
learned file. Everything is checked here, in the parent process, before a worker starts.
The environment itself is :class:`hoapstack.learning.task.PunchEnv`.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any

from hoapstack.constants import TRAINING_PHYSICS_DT
from hoapstack.exceptions import HoapError
from hoapstack.hal.registry import config_class, make_config
from hoapstack.learning.presets import DEFAULT_TASK, TASKS
from hoapstack.learning.rollout import EnvSpec
from hoapstack.model_errors import resolve
from hoapstack.wholebody.controller import ControllerConfig
from hoapstack.wholebody.punch import PunchParams

# The punch of the task: the whole-body controller's fist trajectory, raised and struck
# 0.8 s earlier than its default (impact near 1.40 s instead of 2.2 s). The paper's
# horizon (t up to 4 s) holds nothing after the punch; a shorter episode makes the
# 2000-episode learning run affordable on two cores. (The paper's timing and stroke: the
# "paper" preset, :mod:`.presets`.)
TASK_PUNCH = PunchParams(t_raise=0.1, raise_duration=0.8, t_a=1.3)
BALL_STANCES = ("crouched", "contact")


class TaskError(HoapError):
    """A task that cannot be made: an unknown preset, a bad option value."""


def check_zmp_feedback(beta: object) -> float:
    """beta, the controller's share of measured-ZMP feedback, as a float in [0, 1]
    (:mod:`hoapstack.wholebody.zmp_compensation`; 1 is the paper's pure measured-ZMP law)."""
    if (isinstance(beta, bool) or not isinstance(beta, (int, float))
            or not 0.0 <= beta <= 1.0):
        raise TaskError(f"zmp_feedback (beta) must be a number in [0, 1], got {beta!r}")
    return float(beta)


@dataclass(frozen=True, slots=True)
class TaskConfig:
    """The task's numbers ([m], [s], [m/s]).

    Attributes:
        t_start: first decision (the RBF grid starts at 0.5 s too).
        t_end: episode end (truncation), 0.5 s after the planned impact: the robot must
            also stop its CoM and stay up after the punch.
        decision_dt: time between decisions (50 ms in the paper).
        v_max: bound of the action |a|.
        window_margin: m, the positive-reward window's margin on each side [s].
        reward_scale: k [s^2/m^2].
        fall_penalty: reward on termination.
        min_torso_height, max_tilt: fall thresholds [m], [rad].
        init_spread: reset draws com_offset uniformly in [-spread, spread] unless given.
        contact_fraction: where the ball's surface meets the fist with the CoM held
            still: at x = q + fraction * p of the punch stroke (torso frame). Near 1
            the ball is at the end of the still robot's reach, as in the paper, where
            the CoM must come forward (about +0.02 m) for the arm to reach the ball.
        ball_radius: [m]; the CoM moves along psi, so the torso and fist also move
            sideways (y' = cos(psi) a, 0.58 m per m of x): a ball of a few cm still
            meets a fist that came forward 2-3 cm.
        ball_stance: the stance whose torso turns that contact point into the world:
            "crouched", the start (the arm down); "contact", the still robot's stance with
            its fist at the contact point (:mod:`hoapstack.wholebody.stance`: the torso
            retreats as the arm reaches out, 5.3 mm at the default task's contact point and
            7.3 mm at the paper preset's, so there the still robot meets the ball at the
            fraction's point of the stroke, not later).
    """

    t_start: float = 0.5
    t_end: float = 1.9
    decision_dt: float = 0.05
    v_max: float = 0.2
    window_margin: float = 0.02
    reward_scale: float = 10.0
    fall_penalty: float = -5.0
    min_torso_height: float = 0.2
    max_tilt: float = 0.5
    init_spread: float = 0.0
    contact_fraction: float = 0.8
    ball_radius: float = 0.035
    ball_stance: str = "crouched"

    def __post_init__(self):
        if self.ball_stance not in BALL_STANCES:
            raise TaskError(f"ball_stance must be one of {', '.join(BALL_STANCES)}, got "
                            f"{self.ball_stance!r}")

    def __setstate__(self, state: tuple) -> None:
        """Unpickle (a checkpoint's config): a state from before a field was added at the
        end (``ball_stance``) gets the field's default, so that old runs resume unchanged."""
        names = fields(self)
        values = tuple(state) + tuple(f.default for f in names[len(state):])
        for f, value in zip(names, values, strict=True):
            object.__setattr__(self, f.name, value)


def check_zmp_gain(k: object) -> float:
    """k, the ZMP compensation's fraction of the dead-beat correction per tick, as a float
    in (0, 1] (:mod:`hoapstack.wholebody.zmp_compensation`; 1 is the paper's K)."""
    if (isinstance(k, bool) or not isinstance(k, (int, float)) or not 0.0 < k <= 1.0):
        raise TaskError(f"zmp_gain (k) must be a number in (0, 1], got {k!r}")
    return float(k)


def controller_with(zmp_feedback: object, zmp_gain: object = None) -> ControllerConfig:
    """The task's controller with the measured-ZMP share ``zmp_feedback`` and the gain
    ``zmp_gain`` (None: the controller's), both checked."""
    if zmp_gain is None:
        return ControllerConfig(zmp_feedback=check_zmp_feedback(zmp_feedback))
    return ControllerConfig(zmp_feedback=check_zmp_feedback(zmp_feedback),
                            zmp_gain=check_zmp_gain(zmp_gain))


def env_options(task_dict: dict, model_error: object = "nominal",
                backend_options: dict | None = None, zmp_feedback: float | None = None) -> dict:
    """PunchEnv keyword arguments that rebuild the task of :meth:`PunchEnv.task_dict`
    (starts not randomised: evaluation sets them); the controller's ZMP feedback share
    is the task's (a file from before it was stored: the default) unless ``zmp_feedback``
    is given, its gain k the task's (a file from before it was stored: the default)."""
    task = TaskConfig(**(task_dict["task"] | {"init_spread": 0.0}))
    p = dict(task_dict["punch"])
    p["pre_punch"] = tuple(p["pre_punch"])
    out = {"model_error": model_error, "task": task, "punch": PunchParams(**p)}
    if backend_options:
        out["backend_options"] = dict(backend_options)
    held = task_dict.get("controller", {})
    if zmp_feedback is None:
        zmp_feedback = held.get("zmp_feedback")
    if zmp_feedback is not None:
        out["controller"] = controller_with(zmp_feedback, held.get("zmp_gain"))
    return out


def training_options(backend: str, backend_options: dict | None = None) -> dict:
    """``backend_options`` with the training step :data:`TRAINING_PHYSICS_DT` added when the
    backend has a ``physics_dt`` and neither it nor another servo model was given."""
    options = dict(backend_options or {})
    known = {f.name for f in fields(config_class(backend))}
    if ("physics_dt" in known and "physics_dt" not in options
            and options.get("servo_model", "explicit") == "explicit"):
        options["physics_dt"] = TRAINING_PHYSICS_DT
    return options


_FIDELITY = ("physics_dt", "servo_model")  # how the backend simulates, not what it is


def training_step(spec: EnvSpec) -> float | None:
    """The physics step a training environment runs on [s] (None: the backend's own)."""
    return spec.options.get("backend_options", {}).get("physics_dt")


def evaluation_spec(spec: EnvSpec) -> EnvSpec:
    """A training environment for evaluation: on the backend's own simulation (the 0.2 ms
    reference on DART), not the training step; the robot (plant errors) and the task are
    the training's. ``hoapstack eval`` of the learned file gives the same figures, and the
    file's nominal run is the reference's (its task names that step; the training's is in
    its meta, ``train_physics_dt``)."""
    options = dict(spec.options)
    backend = {k: v for k, v in options.get("backend_options", {}).items()
               if k not in _FIDELITY}
    if backend:
        options["backend_options"] = backend
    else:
        options.pop("backend_options", None)
    return replace(spec, options=options)


def punch_spec(backend: str = "dart", backend_options: dict | None = None,
               init_spread: float = 0.0, model_error: object = "nominal",
               task: str = DEFAULT_TASK, contact_fraction: float | None = None,
               zmp_feedback: float | None = None) -> EnvSpec:
    """The training environment: the preset ``task`` (:data:`~.presets.TASKS`) on
    ``backend`` with ``backend_options`` (on the training step: :func:`training_options`),
    the controller's model wrong by ``model_error`` and its ZMP feedback share
    ``zmp_feedback`` (None: the preset's, else the controller's default; the gain k is
    the preset's, :attr:`~.presets.TaskPreset.controller`), starts spread by ``init_spread``
    [m], the ball at ``contact_fraction`` of the stroke (None: the task's); all checked
    here, before any worker starts."""
    options = training_options(backend, backend_options)
    make_config(backend, **options)
    resolve(model_error)
    if task not in TASKS:
        raise TaskError(f"unknown task preset {task!r}; valid: {', '.join(TASKS)}")
    preset = TASKS[task]
    numbers: dict[str, Any] = preset.task | {"t_start": preset.t_start,
                                             "t_end": preset.t_end, "init_spread": init_spread}
    if contact_fraction is not None:
        numbers["contact_fraction"] = contact_fraction
    env: dict = {"model_error": model_error, "task": TaskConfig(**numbers)}
    if options:
        env["backend_options"] = options
    if preset.punch:
        env["punch"] = PunchParams(**preset.punch)
    law = preset.controller | ({} if zmp_feedback is None else {"zmp_feedback": zmp_feedback})
    if law:
        beta = law.get("zmp_feedback", ControllerConfig().zmp_feedback)
        env["controller"] = controller_with(beta, law.get("zmp_gain"))
    return EnvSpec.for_backend("punch", env, backend)
