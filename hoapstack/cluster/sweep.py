"""What a sweep is: axes of training settings, their product as points, each point's config.

A sweep names values along axes; every combination is a point, one training run. The
axes map onto :class:`~hoapstack.learning.train.TrainConfig` and the task generically:

| axis | values | becomes |
|---|---|---|
| ``algos`` | ac, cmaes | ``TrainConfig.algo`` |
| ``seeds`` | a list, or a range "0-4" | ``TrainConfig.seed`` |
| ``model_errors`` | ``hoapstack.model_errors`` presets | the controller's model error |
| ``plant_errors`` | ``hoapstack.hal.plant_errors`` presets | the backend's ``plant_error`` |
| ``tasks`` | :data:`TASKS` (:mod:`~hoapstack.learning.presets`) | the task, its RBF t window |
| ``ball_placements`` | fractions in (0, 1] | ``TaskConfig.contact_fraction`` (ball place) |
| ``episodes`` | positive integers | ``TrainConfig.episodes`` (default: per learner) |

A condition is a point without its seed: the results average over the seeds of each
condition. Every value is checked when the sweep is made, before any point runs.
"""

from __future__ import annotations

import itertools
import re
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

from hoapstack.constants import REFERENCE_PHYSICS_DT, TRAINING_PHYSICS_DT
from hoapstack.exceptions import HoapError
from hoapstack.hal.exceptions import HalError
from hoapstack.hal.registry import make_config
from hoapstack.learning.presets import TASKS, TaskPreset
from hoapstack.learning.train import ALGOS, DEFAULT_EPISODES, TrainConfig
from hoapstack.model_errors import resolve

__all__ = ["AXES", "TASKS", "Point", "Settings", "Sweep", "SweepError", "TaskPreset",
           "parse_seeds", "replace_settings"]


class SweepError(HoapError):
    """A sweep that cannot be made (an unknown axis or value, a bad seed range)."""


AXES: dict[str, str] = {"algos": "algo", "seeds": "seed", "model_errors": "model_error",
                        "plant_errors": "plant_error", "tasks": "task",
                        "ball_placements": "ball", "episodes": "episodes"}
"""Sweep axis -> the point's field."""
NO_ERROR = ("none", "nominal")


@dataclass(frozen=True, slots=True)
class Settings:
    """What every point shares.

    Attributes:
        workers: rollout workers of each run.
        eval_runs: deterministic evaluation runs of each learned policy (starts +-10 mm).
        init_spread: training start spread [m] (as ``train --init-spread``).
        cma_popsize: CMA-ES population (None: 4 + 3 ln 100 = 17).
        backend: the registered backend the task runs on.
        checkpoint_every: episodes between a run's checkpoints (an interrupted run resumes
            from its last one; a checkpoint costs milliseconds, an episode about a second).
        zmp_feedback: beta of the task's controller, the share of measured-ZMP feedback
            in [0, 1] (as ``train --zmp-feedback``; 1: the paper's pure measured-ZMP law);
            None: the controller's default (0.25).
        physics_dt: the DART physics step the runs train on [s]; None: the training step
            (``TRAINING_PHYSICS_DT``, 0.5 ms). Every sweep made before this setting
            trained on 0.2 ms: such a folder resumes with ``physics_dt = 0.0002``.
    """

    workers: int = 2
    eval_runs: int = 5
    init_spread: float = 0.01
    cma_popsize: int | None = None
    backend: str = "dart"
    checkpoint_every: int = 10
    zmp_feedback: float | None = None
    physics_dt: float | None = None

    def __post_init__(self):
        for name in ("workers", "eval_runs", "checkpoint_every"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise SweepError(f"setting {name} must be a positive integer, got {value!r}")
        if self.cma_popsize is not None and (not isinstance(self.cma_popsize, int)
                                             or self.cma_popsize < 2):
            raise SweepError(f"setting cma_popsize must be an integer >= 2, got "
                             f"{self.cma_popsize!r}")
        if not isinstance(self.init_spread, (int, float)) or not 0 <= self.init_spread <= 0.02:
            raise SweepError(f"setting init_spread must be within [0, 0.02] m, got "
                             f"{self.init_spread!r}")
        beta = self.zmp_feedback
        if beta is not None and (isinstance(beta, bool) or not isinstance(beta, (int, float))
                                 or not 0.0 <= beta <= 1.0):
            raise SweepError(f"setting zmp_feedback must be a number in [0, 1], got {beta!r}")
        dt = self.physics_dt
        if dt is not None and (isinstance(dt, bool) or not isinstance(dt, (int, float))
                               or not dt > 0):
            raise SweepError(f"setting physics_dt must be a positive number [s], got {dt!r}")

    @property
    def step(self) -> float:
        """The physics step the runs train on [s]."""
        return float(self.physics_dt or TRAINING_PHYSICS_DT)

    def as_dict(self) -> dict:
        """The settings as sweep.json holds them; a later setting left at None is left out,
        so that a sweep made before it existed resumes as the same sweep."""
        out = asdict(self)
        if out["zmp_feedback"] is None:
            del out["zmp_feedback"]
        out["physics_dt"] = self.step  # the step in use, so a later default cannot slip in
        if out["physics_dt"] == REFERENCE_PHYSICS_DT:
            del out["physics_dt"]  # what every sweep made before the setting trained on
        return out


@dataclass(frozen=True, slots=True)
class Point:
    """One training run of the sweep."""

    algo: str = "ac"
    seed: int = 0
    model_error: str = "nominal"
    plant_error: str | None = None
    task: str = "default"
    ball: float | None = None
    episodes: int | None = None

    def condition(self, axes: tuple[str, ...]) -> str:
        """A readable name of the point's values on ``axes`` except the seed."""
        parts = [self.algo]
        for axis in axes:
            key = AXES[axis]
            if key in ("algo", "seed"):
                continue
            value = getattr(self, key)
            parts.append(f"{key}={value}" if key != "episodes" else f"{value}ep")
        return " ".join(parts)

    def name(self, axes: tuple[str, ...]) -> str:
        """The run folder's name: the condition, then the seed (safe as a file name)."""
        text = self.condition(axes).replace(" ", "_").replace("=", "-")
        return re.sub(r"[^A-Za-z0-9_.+-]", "", text) + f"_seed{self.seed}"


def parse_seeds(value: Any) -> list[int]:
    """Seeds from a list, an int, "0,1,2" or an inclusive range "0-4"."""
    if isinstance(value, int) and not isinstance(value, bool):
        return [value]
    if isinstance(value, list):
        if not value or not all(isinstance(v, int) and not isinstance(v, bool) for v in value):
            raise SweepError(f"seeds must be integers, got {value!r}")
        return list(value)
    text = str(value).strip()
    if m := re.fullmatch(r"(\d+)\s*-\s*(\d+)", text):
        lo, hi = int(m[1]), int(m[2])
        if hi < lo:
            raise SweepError(f"seed range {text!r} runs backwards")
        return list(range(lo, hi + 1))
    try:
        return [int(v) for v in text.split(",")]
    except ValueError:
        raise SweepError(f"seeds {text!r}: give a list such as 0,1,2 or a range such as 0-4"
                         ) from None


def _as_list(axis: str, value: Any) -> list:
    if axis == "seeds":
        return parse_seeds(value)
    values = value if isinstance(value, list) else str(value).split(",")
    values = [v.strip() if isinstance(v, str) else v for v in values]
    if not values or any(v == "" for v in values):
        raise SweepError(f"axis {axis}: empty value in {value!r}")
    return values


def _check_value(axis: str, v: Any, settings: Settings) -> Any:
    """The axis value as the point holds it, or SweepError naming it."""
    if axis == "algos":
        if v not in ALGOS:
            raise SweepError(f"algos: unknown learner {v!r}; valid: {', '.join(ALGOS)}")
        return v
    if axis == "model_errors":
        v = "nominal" if v in NO_ERROR else v
        try:
            resolve(v)
        except HoapError as err:
            raise SweepError(f"model_errors: {err}") from None
        return v
    if axis == "plant_errors":
        if v in NO_ERROR:
            return None
        try:
            make_config(settings.backend, plant_error=v)
        except HalError as err:
            raise SweepError(f"plant_errors: {err}") from None
        return v
    if axis == "tasks":
        if v not in TASKS:
            raise SweepError(f"tasks: unknown task preset {v!r}; valid: {', '.join(TASKS)}")
        return v
    try:
        number = float(v) if axis == "ball_placements" else int(v)
    except (TypeError, ValueError):
        raise SweepError(f"{axis}: {v!r} is not a number") from None
    if axis == "ball_placements" and not 0.0 < number <= 1.0:
        raise SweepError(f"ball_placements: {v!r} is not a stroke fraction in (0, 1]")
    if axis == "episodes" and (number < 1 or number != float(v)):
        raise SweepError(f"episodes: {v!r} is not a positive integer")
    return number


@dataclass(frozen=True)
class Sweep:
    """The axes given (in order), their checked values, and the shared settings."""

    axes: dict[str, list]
    settings: Settings = field(default_factory=Settings)

    @classmethod
    def make(cls, axes: dict[str, Any], settings: Settings | None = None) -> Sweep:
        """Check every axis and value (SweepError naming the first bad one)."""
        settings = settings or Settings()
        checked: dict[str, list] = {}
        for axis, value in axes.items():
            if axis not in AXES:
                raise SweepError(f"unknown sweep axis {axis!r}; valid: {', '.join(AXES)}")
            values = [_check_value(axis, v, settings) for v in _as_list(axis, value)]
            if len(set(values)) != len(values):
                raise SweepError(f"axis {axis}: a value is given twice in {value!r}")
            checked[axis] = values
        sweep = cls(checked, settings)
        for p in sweep.points():
            sweep.config(p)  # a point that cannot run fails now, before any runs
        return sweep

    @property
    def axis_names(self) -> tuple[str, ...]:
        return tuple(self.axes)

    def points(self) -> list[Point]:
        """Every combination of the axes' values (seeds innermost)."""
        names = [a for a in self.axes if a != "seeds"] + ["seeds"]
        values = [self.axes.get(a, [0]) for a in names]
        return [Point(**{AXES[a]: v for a, v in zip(names, combo, strict=True)})
                for combo in itertools.product(*values)]

    def config(self, p: Point) -> TrainConfig:
        """The point's training configuration."""
        from hoapstack.learning.task import punch_spec  # the task: only now

        s = self.settings
        preset = TASKS[p.task]
        options: dict[str, object] = {}
        if p.plant_error is not None:
            options["plant_error"] = p.plant_error
        if s.physics_dt is not None:
            options["physics_dt"] = s.physics_dt
        env = punch_spec(s.backend, options, init_spread=s.init_spread,
                         model_error=p.model_error, task=p.task, contact_fraction=p.ball,
                         zmp_feedback=s.zmp_feedback)
        episodes = p.episodes or DEFAULT_EPISODES[p.algo]
        cfg = TrainConfig(algo=p.algo, episodes=episodes, seed=p.seed, workers=s.workers,
                          env=env, t_range=(preset.t_start, preset.t_end),
                          cma_popsize=s.cma_popsize,
                          checkpoint_every=s.checkpoint_every)
        if cfg.algo == "cmaes":
            pop = s.cma_popsize or 17
            if episodes < pop:
                raise SweepError(f"episodes {episodes} < the CMA-ES population {pop}: no "
                                 f"generation would run (set cma_popsize or more episodes)")
        return cfg

    def as_dict(self) -> dict:
        return {"axes": self.axes, "settings": self.settings.as_dict()}


def replace_settings(settings: Settings, **changes: Any) -> Settings:
    """``settings`` with the given (not None) fields changed; unknown ones refused."""
    known = {f.name for f in fields(Settings)}
    for key in changes:
        if key not in known:
            raise SweepError(f"unknown sweep setting {key!r}; valid: {', '.join(sorted(known))}")
    return replace(settings, **{k: v for k, v in changes.items() if v is not None})
