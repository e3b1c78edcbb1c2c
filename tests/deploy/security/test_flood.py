"""Issue 22, item 6: a flood at the robot node (10 000 payloads/s for 10 s, as fast as the
sender gets) grows its memory by less than 10 MB; the loop rate during the flood against
the 10 s before it is printed (the goal is >= 90 %; a figure of the machine, not asserted).

A real-time DART robot node with the policy node, and the intruder (``intruder.py
--flood``: garbage, commands of its own session, commands without source info), all over
loopback Zenoh. The loop rate is read from the robot's published state (task ticks per
wall second) over the 10 s before the flood and the 10 s of it; the memory from
``/proc/<pid>/status`` (VmRSS) at the flood's start and end. Slow (a minute of DART):
``pytest -m slow tests/deploy/security/test_flood.py``; it prints its figures.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from hoapstack.deploy.bus import Bus, make_config
from hoapstack.deploy.messages import RobotState
from hoapstack.deploy.nodes.launch import free_port

ROOT = Path(__file__).resolve().parents[3]
LEARNED = ROOT / "examples" / "learned.npz"
INTRUDER = Path(__file__).with_name("intruder.py")
RATE, SECONDS = 10_000, 10.0

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900),
              pytest.mark.skipif(not LEARNED.is_file(), reason="no examples/learned.npz")]


def rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    raise AssertionError("no VmRSS")


@pytest.fixture
def spawn():
    """``spawn(argv)``: a child with its stdout and stderr piped; all killed at teardown."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p))
    started: list[subprocess.Popen] = []

    def start(argv: list[str]) -> subprocess.Popen:
        started.append(subprocess.Popen(argv, env=env, stdin=subprocess.DEVNULL,
                                        stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                        text=True))
        return started[-1]

    try:
        yield start
    finally:
        for p in started:
            if p.poll() is None:
                p.kill()
            try:
                p.communicate(timeout=10)
            except (ValueError, subprocess.TimeoutExpired):
                pass


def lines_of(stream, into: list[str]) -> None:
    threading.Thread(target=lambda: into.extend(ln.rstrip() for ln in stream),
                     daemon=True).start()


def test_a_flood_grows_memory_by_under_10_mb_and_keeps_the_loop_rate(spawn):
    ep = f"tcp/127.0.0.1:{free_port()}"
    base = [sys.executable, "-m", "hoapstack.cli", "deploy", "--json", "--no-record",
            "--policy", str(LEARNED), "--backend", "dart"]
    robot = spawn([*base, "--role", "robot", "--listen", ep, "--duration", "600"])
    spawn([*base, "--role", "policy", "--no-listen", "--connect", ep])
    ticks: list[tuple[float, int]] = []
    observer = make_config(listen=[], connect=[ep])
    observer.insert_json5("connect/retry", "{period_init_ms: 50, period_max_ms: 100}")
    with Bus(observer, "hoap2") as bus:
        bus.subscribe(bus.keys.state, RobotState,
                      lambda s: ticks.append((time.monotonic(), s.tick)))

        def rate_over(seconds: float) -> float:
            start = ticks[-1]
            time.sleep(seconds)
            end = ticks[-1]
            return (end[1] - start[1]) / (end[0] - start[0])

        deadline = time.monotonic() + 600  # a loaded machine runs DART at 50-500 ticks/s
        while not (ticks and ticks[-1][1] >= 2000) and time.monotonic() < deadline:
            time.sleep(0.01)  # past the task (t_end 1.9 s): the robot holds, bound
        assert ticks and ticks[-1][1] >= 2000, "the robot never got past its task"
        unloaded = rate_over(SECONDS)
        intruder = spawn([sys.executable, str(INTRUDER), "--connect", ep, "--flood", str(RATE),
                          "--for", str(SECONDS), "--lifetime", "120"])
        err: list[str] = []
        lines_of(intruder.stderr, err)
        while not any("flooding" in ln for ln in err) and time.monotonic() < deadline:
            time.sleep(0.01)
        rss = [rss_mb(robot.pid)]
        start = ticks[-1]
        for _ in range(int(SECONDS)):
            time.sleep(1.0)
            rss.append(rss_mb(robot.pid))
        end = ticks[-1]
        loaded = (end[1] - start[1]) / (end[0] - start[0])
        while not any("flooded" in ln for ln in err) and time.monotonic() < deadline:
            time.sleep(0.01)
        robot.send_signal(signal.SIGINT)
        out_text, robot_err = robot.communicate(timeout=60)
    sent = int(next(ln for ln in err if "flooded" in ln).split()[1])
    out = json.loads([ln for ln in out_text.splitlines() if ln.startswith("{")][-1])
    by = out["commands_rejected_by"]
    print(f"\nflood: {sent} payloads in {SECONDS:g} s; robot RSS each second "
          f"{[round(r, 1) for r in rss]} MB (+{rss[-1] - rss[0]:.2f}); loop {unloaded:.0f} "
          f"ticks/s before, {loaded:.0f} during ({loaded / unloaded:.1%}); rejected {by}")
    assert sent >= 20_000, sent                  # a flood (the rate is the machine's)
    assert sum(by.values()) >= 0.9 * sent, by    # it reached the robot, and all was rejected
    assert out["fell"] is False and out["commands_received"] == 28, out
    assert rss[-1] - rss[0] < 10.0, rss
    # The loop rate is a figure, not asserted (no wall-clock assertions in tests): the
    # flood's sender shares the 2 cores with the robot here.
