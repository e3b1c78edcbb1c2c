"""Playing a recording's joint targets into DART (``hoapstack replay --mode sim``).

The simulated robot starts in the recorded run's start posture, lock-stepped: a DART
recording's own DART options (its posture: the measured first q carries the simulated
joint sensors' error, ~3 mrad, and would be a wrong start), else the measured first q
(``initial_q``);
each tick it is sent the recorded targets after the HAL clamps (``target_applied``) and
feed-forward velocities, open loop: no controller. The measured joints are compared with
the recorded ones, tick by tick: RMS and max |difference| per joint and overall. A
recording of a DART run replays to ~0 while nothing in it was outside the simulation
(no ball, no push, no model error): what the difference shows is what the recorded run
had that the plain simulation does not, or, for a real robot's recording, how far the
simulation is from the robot under the same commands.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from hoapstack.deploy.record.logs.export import load_arrays
from hoapstack.deploy.record.replay.controller import NotReplayable
from hoapstack.hal.registry import make_backend
from hoapstack.hal.types import JointCommand
from hoapstack.runtime.loop import TickLoop


def replay_sim(path: str | Path, png: str | Path | None = None,
               backend_options: dict[str, Any] | None = None) -> dict[str, Any]:
    """Play ``path``'s targets into a fresh DART robot; the joint differences.

    Args:
        path: a complete recording.
        png: draw the per-joint RMS and the worst joint's angle, recorded and simulated.
        backend_options: extra DART config fields (e.g. ``plant_error``).

    Returns:
        ``ticks``, ``rms_rad`` and ``max_rad`` (overall), ``per_joint`` (name ->
        {``rms_rad``, ``max_rad``}), ``worst_joint``, ``png`` (or None), ``error`` (the
        backend's error reason if the simulated robot faulted, e.g. exploded).

    Raises:
        NotReplayable: no ticks in the recording.
    """
    a = load_arrays(path)
    q_rec, q_set, ff = a["joints.position"], a["joints.target_applied"], a["joints.velocity_ff"]
    n = len(q_rec)
    if n == 0:
        raise NotReplayable(f"{path}: no ticks recorded")
    options = _start_options(json.loads(str(a["metadata"])), q_rec[0]) | (backend_options or {})
    robot = make_backend("dart", **options)
    q_sim = np.full_like(q_rec, np.nan)
    error = None
    with robot:
        robot.activate()
        loop = TickLoop(robot)  # the recorded targets as the law, tick by tick
        try:
            for k in range(n):
                frame = loop.read()
                q_sim[k] = frame.q
                loop.write(frame, JointCommand(q_set[k].copy(), ff[k].copy()))
        except Exception as err:  # a fault ends the replay; the ticks so far are compared
            error = robot.error_reason or str(err)
        names = robot.joint_names
    done = ~np.isnan(q_sim[:, 0])
    diff = np.abs(q_sim[done] - q_rec[done])
    rms = np.sqrt(np.mean(diff ** 2, axis=0))
    worst = int(np.argmax(diff.max(axis=0)))
    out: dict[str, Any] = {
        "file": str(path), "mode": "sim", "ticks": int(done.sum()),
        "rms_rad": float(np.sqrt(np.mean(diff ** 2))), "max_rad": float(diff.max()),
        "per_joint": {name: {"rms_rad": float(rms[j]), "max_rad": float(diff[:, j].max())}
                      for j, name in enumerate(names)},
        "worst_joint": names[worst], "png": str(png) if png else None, "error": error}
    if png:
        _plot(png, a["joints.t"][done], q_rec[done], q_sim[done], rms, names, worst)
    return out


def _start_options(meta: dict, q0: np.ndarray) -> dict[str, Any]:
    """DART options that start where the recorded run started (module docstring)."""
    conf = {k: json.loads(v) for k, v in meta.get("configuration", {}).items()}
    node = conf.get("robot_node")
    run: dict[str, Any] = node if isinstance(node, dict) else conf
    if run.get("backend") == "dart":  # its options (a caller's without them: the defaults)
        options = dict(run.get("backend_options") or {})
        options.pop("realtime", None)  # lock-stepped
        return {k: tuple(v) if isinstance(v, list) else v for k, v in options.items()}
    return {"initial_q": tuple(float(v) for v in q0)}


def _plot(png, t, q_rec, q_sim, rms, names, worst) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(10, 7))
    ax1.bar(range(len(names)), np.degrees(rms))
    ax1.set_xticks(range(len(names)), names, rotation=70, fontsize=7)
    ax1.set_ylabel("RMS |q_sim - q_rec| [deg]")
    ax1.set_title("replay --mode sim: recorded targets into DART, open loop")
    ax2.plot(t, np.degrees(q_rec[:, worst]), label="recorded")
    ax2.plot(t, np.degrees(q_sim[:, worst]), "--", label="DART replay")
    ax2.set_xlabel("t [s]")
    ax2.set_ylabel(f"{names[worst]} [deg]")
    ax2.legend()
    fig.tight_layout()
    fig.savefig(png, dpi=90)
    plt.close(fig)
