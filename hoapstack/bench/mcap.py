"""What recording costs (``hoapstack bench mcap``): the control thread, the writer, the file.

Example::

    from hoapstack.bench.mcap import format_report, measure
    print(format_report(measure(ticks=3000)))

Runs the DART robot lock-stepped under the whole-body controller without recording (the
baseline), then recording in each mode (``process``, ``feeder``, ``thread``;
:mod:`.recorder`). It times
with ``time.perf_counter_ns``:

- ``control_us_*``: the :meth:`~.recorder.Recorder.tick` call on the control thread;
- ``controller_tick_us_*``: the controller's own tick, which a writer thread that holds
  the GIL delays (compare with the baseline's);

and reports the writer's throughput (messages and payload MB per second of its busy
time, and the headroom: that rate over what the 1 kHz channels need), the file's size
per minute of robot time, and ``load_average`` (on a shared 2-core machine the p99s
mostly measure preemption by other processes). Goals: ``control_us`` p50 <= 10 us,
p99 <= 30 us. Figures are measured, never asserted.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np

GOAL_P50_US, GOAL_P99_US = 10.0, 30.0
MODES = ("process", "feeder", "thread")


def _pct(a: list[int]) -> dict[str, float]:
    us = np.asarray(a[1:], dtype=float) * 1e-3  # the first tick builds the world frame
    return {"p50": round(float(np.percentile(us, 50)), 2),
            "p99": round(float(np.percentile(us, 99)), 2),
            "max": round(float(us.max()), 2)}


def _run(ticks: int, mode: str | None, path: Path) -> dict:
    """One lock-stepped run; records to ``path`` in ``mode`` (None: no recorder)."""
    from hoapstack.deploy.record.layout import wholebody_internals
    from hoapstack.deploy.record.recorder import Recorder, RecorderConfig
    from hoapstack.hal.registry import make_backend
    from hoapstack.runtime.controllers import ControllerOptions, make_controller

    clock = time.perf_counter_ns
    backend = make_backend("dart")
    backend.configure()
    backend.activate()
    run = make_controller("wholebody", backend, ControllerOptions(duration=ticks / 1000))
    rec = None
    if mode is not None:
        rec = Recorder(path, backend.model, RecorderConfig(mode=mode),
                       configuration={"bench": "mcap", "ticks": ticks}).start()
    control, tick = [], []
    try:
        frame = backend.read()
        for _ in range(ticks):
            t0 = clock()
            sent = run(frame)
            tick.append(clock() - t0)
            applied = backend.write(sent)
            if rec is not None:
                internals = wholebody_internals(run.controller)
                t0 = clock()
                rec.tick(frame, sent, applied, internals)
                control.append(clock() - t0)
            backend.step()
            frame = backend.read()
    finally:
        stats = rec.close() if rec is not None else {}
        backend.close()
    out: dict = {"controller_tick_us": _pct(tick)}
    if rec is not None:
        out["control_us"] = _pct(control)
        busy = max(stats["busy_seconds"], 1e-9)
        per_tick = stats["messages"] / ticks
        figures: dict = {
            "messages": stats["messages"], "dropped_ticks": stats["dropped_ticks"],
            "lost_ticks": stats["lost_ticks"], "chunks": stats["chunks"],
            "writer_busy_s": round(busy, 3),
            "messages_per_s": round(stats["messages"] / busy),
            "payload_mb_per_s": round(stats["payload_bytes"] / busy / 1e6, 2),
            "headroom": round(stats["messages"] / busy / (per_tick * 1000), 1),
            "file_mb_per_min": round(path.stat().st_size / (ticks / 1000) * 60 / 1e6, 2),
            "payload_mb_per_min": round(stats["payload_bytes"] / (ticks / 1000) * 60 / 1e6, 2),
        }
        out.update(figures)
    return out


def measure(ticks: int = 3000, modes: tuple[str, ...] = MODES) -> dict:
    """Figures of a baseline run and a recorded run per mode (see the module docstring)."""
    out: dict = {"ticks": ticks, "goal_us": {"p50": GOAL_P50_US, "p99": GOAL_P99_US}}
    with tempfile.TemporaryDirectory() as tmp:
        out["baseline"] = _run(ticks, None, Path(tmp) / "none.mcap")
        for mode in modes:
            out[mode] = _run(ticks, mode, Path(tmp) / f"{mode}.mcap")
    first = out["feeder"] if "feeder" in out else out[modes[0]]  # the default mode
    out["control_us_p50"] = first["control_us"]["p50"]
    out["control_us_p99"] = first["control_us"]["p99"]
    out["load_average"] = [round(x, 2) for x in os.getloadavg()]
    return out


def format_report(out: dict) -> str:
    """The figures of :func:`measure` as text, one line per run."""
    lines = [f"mcap recording, {out['ticks']} ticks of the whole-body controller on DART "
             f"(goal control_us p50 <= {GOAL_P50_US:.0f}, p99 <= {GOAL_P99_US:.0f}); "
             f"load {out['load_average']}"]
    base = out["baseline"]["controller_tick_us"]
    lines.append(f"  baseline: controller tick p50 {base['p50']} us, p99 {base['p99']} us")
    for mode in MODES:
        r = out.get(mode)
        if r is None:
            continue
        c, t = r["control_us"], r["controller_tick_us"]
        lines.append(
            f"  {mode}: control_us p50 {c['p50']} p99 {c['p99']} max {c['max']}; controller "
            f"tick p50 {t['p50']} p99 {t['p99']}; writer {r['messages_per_s']} msg/s, "
            f"{r['payload_mb_per_s']} MB/s, headroom x{r['headroom']}; "
            f"{r['file_mb_per_min']} MB/min; dropped {r['dropped_ticks']}")
    return "\n".join(lines)
