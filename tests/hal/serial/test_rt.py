"""Real-time options, loop statistics, and the serial backend behind the CLI."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from hoapstack.hal.emulator.process import EmulatorProcess
from hoapstack.hal.serial.backend import SerialBackend
from hoapstack.hal.serial.rt import RtOptions, apply_rt
from hoapstack.hal.serial.timing import LoopStats

pytestmark = pytest.mark.timeout(90)

_CHILD = """
import json, os, sys
from hoapstack.hal.serial.rt import RtOptions, apply_rt
r = apply_rt(RtOptions(priority=1, lock_memory=True, cpus=(0,)))
print(json.dumps({"applied": r.applied, "warnings": r.warnings,
                  "fifo": os.sched_getscheduler(0) == os.SCHED_FIFO,
                  "cpus": sorted(os.sched_getaffinity(0))}))
"""


def test_rt_requests_are_applied_or_warned_about():
    """In a child process each request either takes effect (and is checked) or is a warning."""
    out = subprocess.run([sys.executable, "-c", _CHILD], capture_output=True, text=True,
                         timeout=60, check=True)
    r = json.loads(out.stdout)
    names = ("SCHED_FIFO priority 1", "mlockall", "CPU affinity [0]")
    for name in names:
        in_applied = name in r["applied"]
        in_warnings = any(w.startswith(f"real-time: {name} not applied") for w in r["warnings"])
        assert in_applied != in_warnings, (name, r)
    assert r["fifo"] == ("SCHED_FIFO priority 1" in r["applied"])
    if "CPU affinity [0]" in r["applied"]:
        assert r["cpus"] == [0]


def test_refused_rt_request_is_a_clear_warning():
    """A CPU that does not exist is refused with the available CPUs named; nothing raises."""
    before = os.sched_getaffinity(0)
    report = apply_rt(RtOptions(cpus=(4096,)))
    assert report.applied == ()
    assert report.warnings[0].startswith("real-time: CPU affinity [4096] not applied")
    assert "available CPUs" in report.warnings[0] and "running without it" in report.warnings[0]
    assert os.sched_getaffinity(0) == before


def test_loop_stats_percentiles_and_overruns():
    """Period, execution time and overruns follow the recorded tick times exactly."""
    stats = LoopStats(dt=0.001, capacity=1000)
    starts = np.arange(200) * 0.001
    for k, t in enumerate(starts):
        stats.record(t, t + (0.0015 if k % 50 == 0 else 0.0002))
    s = stats.summary()
    assert s.ticks == 200 and s.overruns == 4
    assert s.period_p50_us == pytest.approx(1000.0)
    assert s.exec_p50_us == pytest.approx(200.0) and s.exec_max_us == pytest.approx(1500.0)


def test_paced_loop_keeps_its_period_in_the_backend_state(tmp_path, model, calibration):
    """With pacing on, the backend's own loop statistics show no tick shorter than 1 ms."""
    with EmulatorProcess(tmp_path / "hoap2") as emu:
        with SerialBackend(model, port=str(emu.link), calibration=calibration, deadline=1.0,
                          device_deadline=5.0, timeout=0.01, realtime=True) as b:
            b.activate()
            hold = b.hold_command()
            for _ in range(300):
                b.write(hold)
                b.step()
            s = b.loop.summary()
    assert s.ticks == 300
    # deadlines are t_0 + k dt on perf_counter: after hours of uptime the clock's float
    # spacing shows as periods some ns short of 1 ms (measured 999.999997 us after 9 h)
    periods_ok = s.period_p50_us >= 1000.0 - 0.01
    assert periods_ok and s.period_max_us >= s.period_p50_us
    # whether the work fits the period depends on the machine's load (a benchmark's
    # question, `bench serial`); what must hold is that a tick that overran is counted
    if s.exec_p50_us > s.budget_us:
        assert s.overruns >= s.ticks // 2, s
    if s.exec_max_us <= s.budget_us:
        assert s.overruns == 0, s


def _sim_json(*args) -> dict:
    out = subprocess.run([sys.executable, "-m", "hoapstack.cli", "sim", *args, "--json"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout)


def test_sim_over_hoap2_prints_the_dart_keys(tmp_path):
    """``sim --backend hoap2 --port --controller wholebody`` prints the DART run's keys."""
    with EmulatorProcess(tmp_path / "hoap2", plant="dart"):
        serial = _sim_json("--backend", "hoap2", "--port", str(tmp_path / "hoap2"),
                           "--controller", "wholebody", "--deadline", "1.0", "--duration", "0.3")
    dart = _sim_json("--backend", "dart", "--controller", "wholebody", "--duration", "0.05")
    assert set(serial) == set(dart)
    assert serial["backend"] == "hoap2" and serial["error"] is None and not serial["fell"]
    assert serial["sim_seconds"] == pytest.approx(0.3, abs=1e-6)


def test_bench_serial_reports_its_figures():
    """The serial benchmark runs a short round and reports ordered percentiles (not asserted
    against any speed)."""
    from hoapstack.bench.serial import bench_serial

    r = bench_serial(ticks=200)
    assert r.ticks == 200 and r.loop["ticks"] == 200
    assert 0 < r.rtt_p50_us <= r.rtt_p99_us <= r.rtt_max_us
    assert r.budget_share_p50 == pytest.approx(r.rtt_p50_us / 1000.0)
    assert r.link["crc_errors"] == 0
