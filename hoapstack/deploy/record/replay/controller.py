"""Replaying a recording through a fresh whole-body controller (``hoapstack replay``).

The recording holds everything the controller's output depends on: the sensor frame of
every tick it ran (``/joints`` q, dq and t; ``/sensors`` sole forces, IMU, health), the
CoM reference it was given and how it started (``/control`` ``controlled``, ``ref_*``,
``/control/start``), and its configuration (metadata ``configuration.controller_config``).
:func:`replay_controller` builds a new :class:`~hoapstack.wholebody.controller.Controller`
from them, feeds it those frames and references in order and compares its targets and
feed-forward velocities with the recorded ``target_sent`` and ``velocity_ff``, tick by
tick. The controller is deterministic, so for a recording made by this version the
divergence is exactly 0: a regression test of the controller on real data.
"""

from __future__ import annotations

import dataclasses
import json
import types
import typing
from pathlib import Path
from typing import Any

import numpy as np

from hoapstack.deploy.record.logs.export import load_arrays
from hoapstack.deploy.record.sink import RecordingError
from hoapstack.hal.types import Health, SensorFrame
from hoapstack.wholebody.controller import ControllerConfig
from hoapstack.wholebody.references import ComReference

TAKE_OVER = 3
_MODES = {1: "position", 2: "velocity"}


class NotReplayable(RecordingError):
    """The recording lacks what the replay needs (no controller ticks, no configuration,
    gaps in the tick channels)."""


def rebuild(cls: type, values: dict[str, Any]) -> Any:
    """A frozen dataclass from its ``asdict`` JSON: nested dataclasses and tuples restored."""
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name not in values:
            continue
        v, hint = values[f.name], hints[f.name]
        options = typing.get_args(hint) if isinstance(hint, types.UnionType) else (hint,)
        target = next((o for o in options if dataclasses.is_dataclass(o)), None)
        if isinstance(v, dict) and target is not None:
            v = rebuild(target, v)  # type: ignore[arg-type]
        elif isinstance(v, list):
            v = tuple(v)
        kwargs[f.name] = v
    return cls(**kwargs)


def controller_config(metadata: dict) -> ControllerConfig:
    """The recorded :class:`ControllerConfig`; raises :class:`NotReplayable` without one."""
    raw = metadata.get("configuration", {}).get("controller_config")
    if raw is None:
        raise NotReplayable("no controller configuration in the recording (made before "
                            "recordings were replayable, or without the whole-body controller)")
    return rebuild(ControllerConfig, json.loads(raw))


def _frames(a: dict[str, np.ndarray], rows: np.ndarray):
    for k in rows:
        yield k, SensorFrame(float(a["joints.t"][k]), a["joints.position"][k],
                             a["joints.velocity"][k], a["sensors.sole_forces"][k],
                             a["sensors.gyro"][k], a["sensors.accel"][k],
                             Health(int(a["sensors.health"][k])))


def _reference(a: dict[str, np.ndarray], k: int) -> ComReference | None:
    mode = int(a["control.ref_mode"][k])
    if mode == 0:
        return None
    return ComReference(_MODES[mode], a["control.ref_position"][k].copy(),
                        a["control.ref_velocity"][k].copy(),
                        a["control.ref_acceleration"][k].copy())


def replay_controller(path: str | Path, model=None) -> dict[str, Any]:
    """Run a fresh controller on a recording's inputs; the divergence from its outputs.

    Args:
        path: a complete recording (``hoapstack log recover`` a truncated one first).
        model: the robot model (this installation's default when None; the recording's
            URDF must be this one).

    Returns:
        ``ticks`` (controller ticks replayed), ``max_divergence`` [rad or rad/s, the
        largest |difference| of the targets and feed-forward velocities],
        ``max_target_divergence`` [rad], ``max_velocity_divergence`` [rad/s],
        ``first_divergent_tick`` (or None), ``start`` ("take_over" or "measured").

    Raises:
        NotReplayable: no controller ticks, no configuration, or ticks missing.
        RecordingError: the reader's errors for a bad file.
    """
    from hoapstack.model import Hoap2Model
    from hoapstack.wholebody.controller import Controller

    a = load_arrays(path)
    meta = json.loads(str(a["metadata"]))
    config = controller_config(meta)
    if "control.controlled" not in a:
        raise NotReplayable(f"{path}: no /control channel")
    seq = a["joints.seq"]
    if not (np.array_equal(seq, np.arange(len(seq))) and np.array_equal(seq, a["control.seq"])
            and np.array_equal(seq, a["sensors.seq"])):
        raise NotReplayable(f"{path}: ticks missing from the tick channels (dropped while "
                            "recording): the controller's inputs are incomplete")
    rows = np.flatnonzero(a["control.controlled"] > 0)
    if not len(rows):
        raise NotReplayable(f"{path}: the controller never ran in this recording")
    controller = Controller(model if model is not None else Hoap2Model(), config)
    start = int(a["control.controlled"][rows[0]])
    q_from = None
    if start == TAKE_OVER:
        if "control/start.q_from" not in a:
            raise NotReplayable(f"{path}: a take-over without its targets (/control/start)")
        q_from = a["control/start.q_from"][0]
    sent, ff = a["joints.target_sent"], a["joints.velocity_ff"]
    worst_q = worst_v = 0.0
    first_bad = None
    for k, frame in _frames(a, rows):
        ref = _reference(a, k)
        if q_from is not None and k == rows[0]:
            cmd = controller.take_over(frame, q_from, ref)
        else:
            cmd = controller.tick(frame, ref)
        dq = float(np.max(np.abs(cmd.q_target - sent[k])))
        dv = float(np.max(np.abs((cmd.dq_ff if cmd.dq_ff is not None else 0.0) - ff[k])))
        if (dq > 0 or dv > 0) and first_bad is None:
            first_bad = int(seq[k])
        worst_q, worst_v = max(worst_q, dq), max(worst_v, dv)
    return {"file": str(path), "mode": "controller", "ticks": int(len(rows)),
            "max_divergence": max(worst_q, worst_v), "max_target_divergence": worst_q,
            "max_velocity_divergence": worst_v, "first_divergent_tick": first_bad,
            "start": "take_over" if q_from is not None else "measured",
            "safety_tripped": controller.tripped}
