"""The command probes of issue 22 against a real robot node on DART, over loopback Zenoh.

The robot node, the policy node and the intruder (``intruder.py``: a plain peer with its
own session) are separate processes started through the ``procs`` fixture, which kills
whatever still runs at teardown; every wait is bounded. Lock-stepped, the run must be
``hoapstack eval``'s to 1e-9: any attack that got through (each is sent at full speed)
would show in the ball's momentum.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from hoapstack.deploy.nodes.launch import free_port

ROOT = Path(__file__).resolve().parents[3]
LEARNED = ROOT / "examples" / "learned.npz"
INTRUDER = Path(__file__).with_name("intruder.py")

pytestmark = [pytest.mark.timeout(240), pytest.mark.skipif(not LEARNED.is_file(),
                                                           reason="no examples/learned.npz")]


class Proc:
    """A child process whose stdout is kept and whose stderr lines are collected."""

    def __init__(self, argv: list[str]):
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(
            p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p))
        self.popen = subprocess.Popen(argv, env=env, stdin=subprocess.DEVNULL,
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.lines: list[str] = []
        threading.Thread(target=self._read_err, daemon=True).start()

    def _read_err(self) -> None:
        assert self.popen.stderr is not None
        for line in self.popen.stderr:
            self.lines.append(line.rstrip())

    def wait_line(self, text: str, timeout: float) -> str | None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for line in list(self.lines):
                if text in line:
                    return line
            time.sleep(0.01)
        return None

    def json(self, timeout: float = 150.0) -> dict:
        out, _ = self.popen.communicate(timeout=timeout)
        lines = [ln for ln in out.splitlines() if ln.startswith("{")]
        assert lines, f"no JSON; exit {self.popen.returncode}; stderr: {self.lines[-8:]}"
        return json.loads(lines[-1])

    def stop(self) -> None:
        if self.popen.poll() is None:
            self.popen.kill()
        try:
            self.popen.communicate(timeout=10)
        except (ValueError, subprocess.TimeoutExpired):
            pass


@pytest.fixture
def procs():
    """Start processes with ``procs(argv)``; all are killed and reaped at teardown."""
    started: list[Proc] = []

    def start(argv: list[str]) -> Proc:
        started.append(Proc(argv))
        return started[-1]

    try:
        yield start
    finally:
        for p in started:
            p.stop()


@pytest.fixture(scope="module")
def eval_momentum() -> float:
    """``hoapstack eval --policy examples/learned.npz --runs 1 --spread 0``'s figure."""
    from hoapstack.learning.evaluate import learned_task
    from hoapstack.learning.rollout import Job, run_episode

    policy, spec = learned_task(LEARNED)
    env = spec.make()
    try:
        return run_episode(env, Job(policy, False, 1000, {"com_offset": 0.0})).momentum
    finally:
        env.close()


def deploy(role: str, *args: str) -> list[str]:
    return [sys.executable, "-m", "hoapstack.cli", "deploy", "--role", role, "--json",
            "--policy", str(LEARNED), "--backend", "dart", "--no-record", *args]


def test_no_command_of_an_intruder_is_obeyed_and_status_shows_only_the_robot(procs, eval_momentum):
    ep, policy_ep = (f"tcp/127.0.0.1:{free_port()}" for _ in range(2))
    robot = procs(deploy("robot", "--listen", ep, "--clock", "lockstep"))
    intruder = procs([sys.executable, str(INTRUDER), "--connect", ep, "--sniff", policy_ep,
                      "--lifetime", "200"])
    pinned = intruder.wait_line("pinned", 60)  # the 2**64-1 command is sent before the policy
    assert pinned is not None, intruder.lines
    intruder_zid = pinned.split()[1]
    policy = procs(deploy("policy", "--listen", policy_ep, "--connect", ep))
    # while the run goes on: hoapstack status shows the robot's own status; the intruder's
    # fake reply and token never reach it (status links to the robot only, which forwards no
    # other peer's replies or tokens; a reply that did arrive would be named:
    # test_secure_default.py, test_status_names_a_session_that_is_not_the_robot)
    status = procs([sys.executable, "-m", "hoapstack.cli", "status", "--connect", ep, "--json"])
    st = status.json(60)
    assert status.popen.returncode == 0, st
    assert st["robot_session"] != intruder_zid and intruder_zid not in st["other_repliers"], st
    assert st["nodes"] == ["robot"], st
    assert st["status"] is not None and st["status"]["lifecycle"] != "finalized", st

    out = robot.json()
    intruder.popen.terminate()
    assert intruder.wait_line("attacks", 10) is not None, intruder.lines[-3:]
    attacks = int(intruder.wait_line("attacks", 1).split()[1])
    why = (out["commands_rejected_by"], attacks, robot.lines[-6:])
    # the verdict: the real policy's 28 commands, each used; the run is eval's; it stands
    assert out["commands_received"] == 28, why
    assert out["ball_momentum"] == pytest.approx(eval_momentum, abs=1e-9), why
    assert out["fell"] is False and out["stale_events"] == 0 and out["stopped_by"] is None, why
    # each probe rejected and counted under its own code
    by = out["commands_rejected_by"]
    assert by.get("tick_ahead", 0) >= 1, why                      # the pin
    assert attacks >= 20, why
    assert by.get("sender", 0) >= 2 * attacks - 2, why            # own session, no source
    assert by.get("seq", 0) >= 2 * attacks - 2, why               # replay, seq far ahead
    assert by.get("stamp", 0) >= attacks - 1, why                 # an hour old
    assert by.get("tick_old", 0) >= attacks - 1, why              # 500 ticks old
    binding = out["policy_binding"]
    assert len(binding["bindings"]) == 1 and binding["bound"]["zid"] != intruder_zid, binding
    assert binding["bound"]["at_tick"] == 500, binding  # the first decision (t_start 0.5 s)
    policy.stop()
