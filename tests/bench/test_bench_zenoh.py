"""``hoapstack bench zenoh`` at a tiny size: its JSON has every figure, each finite.

The figures are measured, never asserted (the goals are printed). The command runs in its
own process group, killed whole at teardown: its bench child and deploy nodes go with it.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
LEARNED = ROOT / "examples" / "learned.npz"


@pytest.mark.timeout(120)
@pytest.mark.skipif(not LEARNED.is_file(), reason="no examples/learned.npz")
def test_bench_zenoh_json_has_finite_figures():
    proc = subprocess.Popen([sys.executable, "-m", "hoapstack.cli", "bench", "zenoh", "--json",
                             "--states", "300", "--deploy-seconds", "0.3", "--policy",
                             str(LEARNED)], stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=100)
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # the bench child and both deploy nodes too
        except ProcessLookupError:
            pass
        proc.communicate(timeout=10) if proc.poll() is None else None
    assert proc.returncode == 0, err[-800:]
    d = json.loads(out)
    w, dep = d["wire"], d["deploy"]
    assert set(w["command_latency_us"]) == {"p50", "p99", "max"}
    figures = [*w["command_latency_us"].values(), w["loop_overrun_fraction"],
               *w["loop_late_us"].values(), dep["overrun_fraction"], dep["tick_rate"]]
    assert all(math.isfinite(v) for v in figures), d
    assert w["states_published"] == 300 and 0 <= w["lost"] <= 300
    assert w["states_received"] + w["lost"] == 300 and w["commands"] >= 10
    assert 0 < w["command_latency_us"]["p50"] <= w["command_latency_us"]["max"]
    assert dep["ticks"] >= 300 and 0 <= dep["overruns"] <= dep["robot_ticks"]  # settles to 0.5 s
    assert set(d["goals"]) == {"command_latency_p99_us", "lost", "overrun_fraction"}


def test_the_wire_loop_says_which_scheduling_it_got():
    """SCHED_FIFO where permitted, else normal scheduling and the refusal: as the kernel says."""
    code = ("import os; from hoapstack.bench.zenoh import _scheduling; "
            "print(_scheduling(10)); print(os.sched_getscheduler(0) == os.SCHED_FIFO)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, check=True).stdout.splitlines()
    assert (out[0] == "SCHED_FIFO 10") == (out[1] == "True"), out
    assert out[0] == "SCHED_FIFO 10" or out[0].startswith("normal scheduling (SCHED_FIFO 10 "
                                                            "refused"), out
    from hoapstack.bench.zenoh import _scheduling

    assert _scheduling(None) == "normal scheduling"
