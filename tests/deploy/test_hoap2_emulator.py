"""``hoapstack deploy --backend hoap2`` end to end against the emulator's DART plant.

Three processes on this host: the emulator (a pty, DART underneath), the robot node
(serial backend, the no-ball task) and the policy node (Zenoh on loopback). The run must
complete: no fall by what the robot senses and by the plant's ground truth, the policy's
commands received, the time taken from the frames' stamps, the overruns counted and the
shortfall from 1 kHz reported; the run is recorded and a fresh controller replays it to a
divergence of exactly 0 (``hoapstack replay --mode controller``). The serial loop runs at
about half rate here (the plant shares the 2 cores), so the host deadline is 0.2 s: the
default 20 ms is a real robot's and trips on a scheduling gap of a loaded machine, not on
the robot.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from hoapstack.hal.emulator.process import EmulatorProcess

ROOT = Path(__file__).resolve().parents[2]
LEARNED = ROOT / "examples" / "learned.npz"
DURATION = 2.2  # [s] task clock: the decision window (0.5-1.9 s) and 0.3 s of the hold
RAMP = 1.0      # [s] a short start-up ramp (the test is about the task, not the ramp)

pytestmark = [pytest.mark.timeout(120), pytest.mark.skipif(not LEARNED.is_file(),
                                                           reason="no examples/learned.npz")]


@pytest.fixture
def emulator(tmp_path):
    """The emulator with the DART plant on a pty; stopped (SIGTERM, then SIGKILL) at teardown."""
    emu = EmulatorProcess(tmp_path / "hoap2", plant="dart")
    try:
        emu.start()
        yield emu
    finally:
        emu.stop()


def _env() -> dict:
    return dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p))


def _deploy(port: Path, timeout: float, record: Path) -> tuple[dict, str]:
    """Run ``hoapstack deploy`` (both nodes) to its end; its JSON summary and stderr.

    It runs in its own process group, killed whatever happens (the nodes are its children).
    """
    argv = [sys.executable, "-m", "hoapstack.cli", "deploy", "--backend", "hoap2",
            "--port", str(port), "--deadline", "0.2", "--yes", "--policy", str(LEARNED),
            "--ramp", repr(RAMP), "--duration", repr(DURATION), "--record", str(record),
            "--json"]
    proc = subprocess.Popen(argv, env=_env(), stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    lines = [ln for ln in out.splitlines() if ln.startswith("{")]
    assert proc.returncode == 0 and lines, f"deploy exited {proc.returncode}: {err[-2000:]}"
    return json.loads(lines[-1]), err


def test_hoap2_no_ball_run_completes_on_the_emulator(emulator, tmp_path):
    record = tmp_path / "hoap2.mcap"
    result, err = _deploy(emulator.link, timeout=100.0, record=record)
    emulator.stop()
    plant = json.loads(emulator.stdout.strip().splitlines()[-1])

    assert result["backend"] == "hoap2" and result["task"] == "no-ball", result
    assert result["fell"] is False, (result["fall_reason"], err[-2000:])
    assert result["ended_held"] is True and result["end_reason"] == "time"
    # the task's length by the frames' stamps: the run, then the stop (0.5 s decelerate and
    # hold, 0.2 s frozen); one plant tick per exchange, so it equals the ticks counted
    assert result["t"] == pytest.approx(DURATION + 0.7, abs=0.01)
    assert result["t"] == pytest.approx(result["ticks"] * 1e-3, abs=0.005)
    assert result["commands_received"] >= 25  # 28 decisions in the window
    assert result["commands_rejected"] == 0 and result["commands_refused"] == 0
    # below rate here, and it says by how much; every robot tick is counted
    assert 0.0 < result["rate_fraction"] <= 1.0
    assert 0 <= result["overruns"] <= result["robot_ticks"]
    assert result["robot_ticks"] >= round((RAMP + 0.5 + DURATION) / 1e-3)
    # the plant's ground truth: both feet down, the torso where it started, the CoM over
    # the soles (x within +-47 mm, y within +-70 mm of their middle)
    truth, start = plant["truth"], plant["start_truth"]
    assert {"l_foot", "r_foot"} <= set(truth["contacts"]), truth
    assert abs(truth["torso_pose"][2] - start["torso_pose"][2]) < 0.01
    assert abs(truth["com"][0]) < 0.035 and abs(truth["com"][1]) < 0.05, truth["com"]
    # the ramp -> controller hand-over bumpless at the soles (the feed-forward lead must not
    # step the targets). Not the stop's: 0.3 s after the hold the plant's contact forces
    # still chatter by 1-4 N a tick whatever the commands (test_handovers: at rest, DART)
    steps = result["handover_max_force_step_n"]
    assert steps["start"] <= 2.1, steps

    # recorded, every tick of the robot (ramp and frozen targets with controlled = 0), and
    # a fresh controller on the recorded frames and references gives the recorded targets
    assert result["recording"] == str(record)
    rep = subprocess.run([sys.executable, "-m", "hoapstack.cli", "replay", str(record),
                          "--mode", "controller", "--json"], env=_env(), capture_output=True,
                         text=True, timeout=60)
    assert rep.returncode == 0, rep.stderr[-2000:]
    got = json.loads(rep.stdout)
    assert got["max_divergence"] == 0.0 and got["start"] == "take_over", got
    # the controller ran the task and the stop's 0.5 s: every tick of it replayed
    assert got["ticks"] >= round((DURATION + 0.5) / 1e-3) - 5


def test_a_link_lost_mid_task_ends_the_run_with_a_summary(emulator, tmp_path):
    """The device stops answering mid-task (the emulator frozen, SIGSTOP, as a hung USB
    adapter would): the backend faults and holds, and the node still finishes the run: exit
    1 with its JSON summary naming the fault, a ``fault`` phase, the recording closed and
    replayable up to the fault (a fresh controller gives the recorded targets)."""
    record = tmp_path / "lost.mcap"
    argv = [sys.executable, "-m", "hoapstack.cli", "deploy", "--backend", "hoap2",
            "--port", str(emulator.link), "--deadline", "0.2", "--yes", "--policy",
            str(LEARNED), "--ramp", repr(RAMP), "--duration", repr(DURATION), "--record",
            str(record), "--json"]
    proc = subprocess.Popen(argv, env=_env(), stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    err: list[str] = []
    try:
        for line in proc.stderr:  # the robot node's phases, as they happen
            err.append(line)
            if "hold -> task" in line:
                break
        emulator.send_signal(signal.SIGSTOP)
        try:
            out, rest = proc.communicate(timeout=60)
        finally:
            emulator.send_signal(signal.SIGCONT)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    stderr = "".join(err) + rest
    lines = [ln for ln in out.splitlines() if ln.startswith("{")]
    assert proc.returncode == 1 and lines, f"deploy exited {proc.returncode}: {stderr[-2000:]}"
    result = json.loads(lines[-1])
    assert "no valid STATE" in result["fault"], result
    assert result["end_reason"] == f"fault: {result['fault']}"
    assert result["ended_held"] is False
    assert [p["phase"] for p in result["phases"]][-1] == "fault"
    assert "error: the robot stopped on a fault" in stderr
    rep = subprocess.run([sys.executable, "-m", "hoapstack.cli", "replay", str(record),
                          "--mode", "controller", "--json"], env=_env(), capture_output=True,
                         text=True, timeout=60)
    assert rep.returncode == 0, rep.stderr[-2000:]
    got = json.loads(rep.stdout)
    assert got["max_divergence"] == 0.0 and got["ticks"] > 0, got
