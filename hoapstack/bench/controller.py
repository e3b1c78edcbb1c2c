"""Time of one whole-body controller tick [us] (``hoapstack bench controller``).

Example::

    from hoapstack.bench.controller import format_report, measure
    print(format_report(measure(ticks=3000)))

Runs the DART robot lock-stepped under the whole-body controller (punch
scenario by default, so the arm task and the velocity scaling run too) and
times only ``Controller.tick`` with ``time.perf_counter_ns`` around each
call (``tick_us_*``: live, with DART's step between ticks evicting caches).
It then replays the recorded frames through a fresh controller, which
computes the same commands, timing ticks back to back (``replay_us_*``:
the hot-cache figure, closer to a deployment loop whose other work is a
serial exchange). Reports p50, p99, max and mean. The controller runs its
compiled tick (the default); the frames are also replayed through the
readable reference (``Controller(compiled=False)``), timed alike
(``reference_replay_us_*``), and ``reference_max_diff`` is the largest
difference of any target or feed-forward rate between the two over the run
[rad, rad/s] (the goal: <= 1e-9). A last pass replays the frames with timers
around the compiled tick's stages (``stages_us``: median per tick of
pinocchio's pass, everything before the safety monitor (sense: the
kinematics, step 1, the CoM error, the chatter; pinocchio's pass included),
steps 2-5 (balance) and the whole tick; each
timer adds its own call, so the stages are slightly above their share of
the plain tick). ``load_average`` is the
machine's 1/5/15-minute load at the end: on a shared 2-core machine the p99
mostly measures preemption by other processes. The goal on this project's
2-core machine is p50 <= 50 us and p99 <= 150 us; figures are measured,
never asserted.
"""

from __future__ import annotations

import os
import time
from collections import defaultdict

import numpy as np

from hoapstack.bench import Progress

GOAL_P50_US, GOAL_P99_US = 50.0, 150.0
GOAL_MAX_DIFF = 1e-9  # [rad], [rad/s]: the compiled tick against the readable reference


def measure(ticks: int = 3000, punch: bool = True, progress: Progress | None = None) -> dict:
    """Tick times [us] of the controller driving the DART robot."""
    from hoapstack.hal.dart.backend import DartBackend
    from hoapstack.wholebody.controller import Controller, ControllerConfig
    from hoapstack.wholebody.punch import PunchParams

    backend = DartBackend()
    backend.configure()
    backend.activate()
    controller = Controller(backend.model,
                            ControllerConfig(punch=PunchParams() if punch else None))
    times = np.zeros(ticks)
    clock = time.perf_counter_ns
    frames = []
    for k in range(ticks):
        frame = backend.read()
        frames.append(frame)
        t0 = clock()
        command = controller.tick(frame)
        times[k] = (clock() - t0) * 1e-3
        backend.write(command)
        backend.step()
        if progress is not None and (k + 1) % 100 == 0:
            progress.update(100)
    backend.close()
    replay, commands = replay_times(Controller(backend.model, controller.config), frames)
    reference, expected = replay_times(Controller(backend.model, controller.config,
                                                  compiled=False), frames)
    stages = stage_times(Controller(backend.model, controller.config), frames)
    # the first tick builds the world frame: not timed
    times, replay, reference = times[1:], replay[1:], reference[1:]
    return {
        "tick_us_p50": float(np.percentile(times, 50)),
        "tick_us_p99": float(np.percentile(times, 99)),
        "tick_us_max": float(times.max()),
        "tick_us_mean": float(times.mean()),
        "replay_us_p50": float(np.percentile(replay, 50)),
        "replay_us_p99": float(np.percentile(replay, 99)),
        "replay_us_mean": float(replay.mean()),
        "reference_replay_us_p50": float(np.percentile(reference, 50)),
        "reference_replay_us_p99": float(np.percentile(reference, 99)),
        "reference_max_diff": float(np.abs(commands - expected).max()),
        "stages_us": stages,
        "load_average": [round(x, 2) for x in os.getloadavg()],
        "ticks": int(len(times)),
        "scenario": "punch" if punch else "stance",
        "goal_us": {"p50": GOAL_P50_US, "p99": GOAL_P99_US},
        "goal_max_diff": GOAL_MAX_DIFF,
        "tripped": controller.tripped,
    }


def replay_times(controller, frames) -> tuple[np.ndarray, np.ndarray]:
    """Tick times [us] of ``controller`` replaying ``frames`` back to back, and its
    commands, (ticks, 42): the targets and the feed-forward rates of each tick."""
    clock = time.perf_counter_ns
    times, commands = np.zeros(len(frames)), np.zeros((len(frames), 42))
    for k, frame in enumerate(frames):
        t0 = clock()
        command = controller.tick(frame)
        times[k] = (clock() - t0) * 1e-3
        commands[k] = np.r_[command.q_target, command.dq_ff]
    return times, commands


# stage name -> (object path from the controller, method); timed per call
_STAGES = {
    "pinocchio": ("ik.kin", "pin_pass"),  # the pass of pinocchio inside the sense stage
    "sense": ("", "_sense"),
    "balance": ("_balance", "step"),
}


def stage_times(controller, frames) -> dict:
    """Median time per tick [us] of each stage in ``_STAGES``, replaying ``frames``.

    Wraps the methods on the instances only (the classes stay untouched).
    """
    clock = time.perf_counter_ns
    per_tick: dict[str, float] = defaultdict(float)
    rows: dict[str, list[float]] = defaultdict(list)

    def timed(name, fn):
        def call(*args, **kwargs):
            t0 = clock()
            out = fn(*args, **kwargs)
            per_tick[name] += (clock() - t0) * 1e-3
            return out
        return call

    controller.tick(frames[0])  # the first tick builds the world frame and the balance
    for name, (path, method) in _STAGES.items():
        obj = controller
        for part in filter(None, path.split(".")):
            obj = getattr(obj, part)
        setattr(obj, method, timed(name, getattr(obj, method)))
    for frame in frames[1:]:
        per_tick.clear()
        t0 = clock()
        controller.tick(frame)
        total = (clock() - t0) * 1e-3
        for name in _STAGES:
            rows[name].append(per_tick[name])
        rows["tick"].append(total)
    return {name: round(float(np.median(v)), 2) for name, v in rows.items()}


def format_report(out: dict) -> str:
    """The figures of :func:`measure` as two lines of text."""
    return (f"controller tick ({out['scenario']}, {out['ticks']} ticks): "
            f"p50 {out['tick_us_p50']:.1f} us, p99 {out['tick_us_p99']:.1f} us, "
            f"max {out['tick_us_max']:.1f} us; replayed back to back: p50 "
            f"{out['replay_us_p50']:.1f} us, p99 {out['replay_us_p99']:.1f} us "
            f"(goal p50 <= {GOAL_P50_US:.0f}, p99 <= {GOAL_P99_US:.0f}); load "
            f"{out['load_average']}\n"
            f"readable reference replayed: p50 {out['reference_replay_us_p50']:.1f} us; "
            f"largest difference of the commands {out['reference_max_diff']:.1e} "
            f"(goal <= {GOAL_MAX_DIFF:.0e})\n"
            "replayed stages (median us per tick): " +
            ", ".join(f"{k} {v:.1f}" for k, v in out["stages_us"].items()))
