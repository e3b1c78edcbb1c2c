"""A whole-body run: the controller plus its reference schedule, a push, metrics and a log.

:class:`WholeBodyRun` is the ``frame -> JointCommand`` callable that
:func:`hoapstack.runtime.loop.run_loop` drives. The :class:`Controller`
inside it sees only sensor frames; the run, being the experiment, may also
push the simulated robot and read ground truth for its metrics (CoM error
against the true CoM, ball momentum).

Log format (``save``: one ``.npz``, arrays per tick n, read back by
:func:`load_log` and ``hoapstack plot``):

- ``t`` (n,) [s]; ``com`` (n, 3) controller estimate [m]; ``com_true`` (n, 3)
  ground truth (NaN without); ``com_ref`` (n, 2); ``zmp``, ``zmp_objective`` (n, 2);
  ``zmp_margin`` (n,); ``fist``, ``fist_target`` (n, 3) torso frame;
  ``ball``, ``ball_velocity`` (n, 3) ball position [m], velocity [m/s] (NaN without);
- ``polygon`` (k, 2) the support polygon; ``meta``: a JSON string (version,
  config, summary).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from hoapstack.constants import TICK
from hoapstack.exceptions import HoapError
from hoapstack.hal.backend import Backend
from hoapstack.hal.capabilities import HasBall, Pushable, require
from hoapstack.hal.types import JointCommand, SensorFrame
from hoapstack.model import Hoap2Model
from hoapstack.runtime.controllers import ControllerOptions
from hoapstack.runtime.loop import ControlStep, run_controller
from hoapstack.wholebody.controller import Controller
from hoapstack.wholebody.references import Hold

LOG_VERSION = 1
LOG_KEYS = ("t", "com", "com_true", "com_ref", "zmp", "zmp_objective", "zmp_margin", "fist",
            "fist_target", "ball", "ball_velocity", "polygon")


class LogError(HoapError):
    """A run log that is missing, not an .npz, or lacks the arrays a plot needs."""


@dataclass(frozen=True, slots=True)
class Push:
    """A horizontal push at the torso: ``impulse`` [N s] over ``duration`` [s] from ``t`` [s]."""

    impulse: float
    direction: str = "x"
    t: float = 1.0
    duration: float = 0.1

    def force(self) -> np.ndarray:
        axis = {"x": 0, "y": 1}.get(self.direction)
        if axis is None:
            raise HoapError(f"push direction must be x or y, got {self.direction!r}")
        f = np.zeros(3)
        f[axis] = self.impulse / self.duration
        return f


class WholeBodyRun:
    """Drive a :class:`Controller` tick by tick and record what happened.

    Args:
        backend: the (active) backend, used only to push and for the ball's mass.
        controller: the whole-body controller.
        schedule: CoM reference schedule (``.at(t, origin)``), default hold.
        push: an optional :class:`Push`.
        capacity: ticks to preallocate the log for (grows if exceeded).
    """

    def __init__(self, backend: Backend, controller: Controller, schedule=None,
                 push: Push | None = None, capacity: int = 10_000):
        self.backend, self.controller = backend, controller
        self.schedule = schedule if schedule is not None else Hold()
        self.push = push
        if push is not None:
            require(backend, Pushable, "be pushed")
        self._pushed = False
        self.n = 0
        self._alloc(capacity)
        self.ball_mass = backend.ball_mass() if isinstance(backend, HasBall) else math.nan

    def __call__(self, frame: SensorFrame) -> JointCommand:
        return self.control(frame).command

    def control(self, frame: SensorFrame) -> ControlStep:
        """One tick of the controller on the schedule's reference (and the push)."""
        c = self.controller
        t = c.time(frame) if c.q_target is not None else 0.0
        origin = c.com_origin if c.q_target is not None else None
        ref = self.schedule.at(t, origin) if origin is not None else None
        step = run_controller(c, frame, ref)
        if self.push is not None and not self._pushed and c.state.t >= self.push.t:
            require(self.backend, Pushable, "be pushed").push(self.push.force(),
                                                              self.push.duration)
            self._pushed = True
        self._record(frame)
        return step

    # -- metrics -------------------------------------------------------------------
    def summary(self) -> dict:
        """CoM error (true CoM when known) and ZMP margin over the run, counts, ball momentum."""
        n = self.n
        com = self.log["com_true"][:n] if np.isfinite(self.log["com_true"][:n]).all() \
            else self.log["com"][:n]
        err = np.hypot(*(com[:, :2] - self.log["com_ref"][:n]).T) if n else np.zeros(1)
        c = self.controller
        out = {
            "com_rms_error_m": float(np.sqrt(np.mean(err ** 2))),
            "com_max_error_m": float(err.max()),
            "zmp_min_margin_m": float(self.log["zmp_margin"][:n].min()) if n else math.nan,
            "controller_ticks": c.ticks,
            "limit_count": int(c.limit_counts.sum()),
            "limits": {c.model.joint_names[i]: int(k) for i, k in enumerate(c.limit_counts) if k},
            "safety_trip": c.tripped,
            **c.com_bias.summary(),
        }
        if c.config.punch is not None:
            out["ball_momentum"] = self.ball_momentum()
        return out

    def ball_momentum(self) -> float:
        """Largest horizontal ball momentum m |v_xy| seen [kg m/s].

        Horizontal only: the fist alone sets it (the stand is frictionless), while the
        vertical speed grows as the knocked-off ball falls to the floor.
        """
        v = self.log["ball_velocity"][: self.n, :2]
        if self.n == 0 or not np.isfinite(v).all():
            return math.nan
        return float(self.ball_mass * np.hypot(v[:, 0], v[:, 1]).max())

    # -- log -----------------------------------------------------------------------
    def save(self, path: str | Path) -> None:
        """Write the log as one .npz (format in the module docstring)."""
        n = self.n
        arrays = {k: self.log[k][:n] for k in LOG_KEYS if k != "polygon"}
        polygon = self.controller.polygon
        arrays["polygon"] = polygon.vertices if polygon is not None else np.zeros((0, 2))
        meta = {"version": LOG_VERSION, "config": _jsonable(asdict(self.controller.config)),
                "summary": self.summary()}
        np.savez_compressed(path, meta=np.array(json.dumps(meta)),
                            **arrays)  # type: ignore[arg-type]

    def _alloc(self, capacity: int) -> None:
        shapes = {"t": (), "com": (3,), "com_true": (3,), "com_ref": (2,), "zmp": (2,),
                  "zmp_objective": (2,), "zmp_margin": (), "fist": (3,), "fist_target": (3,),
                  "ball": (3,), "ball_velocity": (3,)}
        old = getattr(self, "log", None)
        self.log = {k: np.full((capacity, *s), np.nan) for k, s in shapes.items()}
        if old is not None:
            for k in shapes:
                self.log[k][: self.n] = old[k][: self.n]

    def _record(self, frame: SensorFrame) -> None:
        if self.n == len(self.log["t"]):
            self._alloc(2 * self.n)
        s, L, i = self.controller.state, self.log, self.n
        L["t"][i] = s.t
        L["com"][i] = s.com
        L["com_ref"][i] = s.com_ref
        L["zmp"][i] = s.zmp
        L["zmp_objective"][i] = s.zmp_objective
        L["zmp_margin"][i] = s.zmp_margin
        L["fist"][i] = s.fist
        L["fist_target"][i] = s.fist_target
        if frame.truth is not None:
            L["com_true"][i] = frame.truth.com
            L["ball"][i] = frame.truth.ball_position
            L["ball_velocity"][i] = frame.truth.ball_velocity
        self.n += 1


def load_log(path: str | Path) -> dict:
    """Read a run log back; raises :class:`LogError` naming what is wrong."""
    p = Path(path)
    if not p.is_file():
        raise LogError(f"run log not found: {p}")
    try:
        with np.load(p, allow_pickle=False) as data:
            out = {k: data[k] for k in data.files}
    except (OSError, ValueError) as err:
        raise LogError(f"{p}: not a run log (.npz): {err}") from err
    missing = [k for k in (*LOG_KEYS, "meta") if k not in out]
    if missing:
        raise LogError(f"{p}: run log lacks {', '.join(missing)}")
    try:
        out["meta"] = json.loads(str(out["meta"]))
    except json.JSONDecodeError as err:
        raise LogError(f"{p}: run log meta is not JSON: {err}") from err
    return out


def _jsonable(value):
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value


def make_sim_controller(backend: Backend, options: ControllerOptions | None = None
                        ) -> WholeBodyRun:
    """Factory for ``hoapstack sim --controller wholebody``: the controller (with the punch
    when asked), the CoM reference schedule and the push of ``options``."""
    from hoapstack.wholebody import references
    from hoapstack.wholebody.controller import ControllerConfig
    from hoapstack.wholebody.punch import PunchParams

    o = options if options is not None else ControllerOptions()
    config = ControllerConfig(punch=PunchParams() if o.punch else None)
    schedule = references.parse(o.com_ref)
    push = Push(o.push, o.push_dir, t=o.push_at) if o.push else None
    model = backend.model
    if o.model_error != "nominal":  # the controller's model is wrong, the robot is not
        model = Hoap2Model(backend.model.urdf_path, error=o.model_error)
    return WholeBodyRun(backend, Controller(model, config), schedule, push,
                        capacity=int(round(o.duration / TICK)) + 10)
