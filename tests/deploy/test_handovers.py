"""The robot node's hand-overs are bumpless: start (ramp -> controller), stale, resume, stop.

DART lock-stepped (simulated time, so the run is the same on a loaded machine; in real
time the no-ball task's outcome still varies with the scheduling, see issue 10's note),
the no-ball task, the robot node and a policy node that withholds two decisions
(``withholding_policy.py``) as separate processes on loopback: the command stream goes
stale (the robot decelerates to a hold), then resumes (the commands fade back in). After
each hand-over the total sole force, through a 5-tick running median, may change by at
most 2.1 N (3 % of the weight) between two ticks, for 20 ticks
(:mod:`hoapstack.deploy.nodes.handovers`): the moving robot's contacts alone spike the
raw force by up to 6 N in single ticks."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from hoapstack.deploy.nodes.launch import free_port

ROOT = Path(__file__).resolve().parents[2]
LEARNED = ROOT / "examples" / "learned.npz"
POLICY = Path(__file__).with_name("withholding_policy.py")
MAX_STEP = 2.1  # [N]

pytestmark = [pytest.mark.timeout(150), pytest.mark.skipif(not LEARNED.is_file(),
                                                           reason="no examples/learned.npz")]


@pytest.fixture
def spawn():
    """``spawn(argv)`` starts a process in its own group; every group is killed at teardown."""
    started: list[subprocess.Popen] = []
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p))

    def start(argv: list[str]) -> subprocess.Popen:
        started.append(subprocess.Popen(argv, env=env, stdin=subprocess.DEVNULL,
                                        stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                        text=True, start_new_session=True))
        return started[-1]

    try:
        yield start
    finally:
        for proc in started:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()


def test_every_handover_of_the_robot_node_is_bumpless(spawn):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    robot = spawn([sys.executable, "-m", "hoapstack.cli", "deploy", "--role", "robot",
                   "--backend", "dart", "--task", "no-ball", "--clock", "lockstep",
                   "--listen", endpoint, "--policy", str(LEARNED), "--json"])
    policy = spawn([sys.executable, str(POLICY), "--connect", endpoint, "--policy",
                    str(LEARNED), "--withhold", "550,600", "--lifetime", "120"])
    out, err = robot.communicate(timeout=120)
    policy.send_signal(signal.SIGTERM)
    _, policy_err = policy.communicate(timeout=20)
    lines = [ln for ln in out.splitlines() if ln.startswith("{")]
    assert robot.returncode == 0 and lines, f"robot exited {robot.returncode}: {err[-2000:]}"
    result = json.loads(lines[-1])
    assert "withheld 2" in policy_err, policy_err[-1000:]

    assert result["fell"] is False, result["fall_reason"]
    names = [p["phase"] for p in result["phases"]]
    assert {"start", "stale", "resume", "stop"} <= set(names), names
    assert names.index("stale") < names.index("resume") < names.index("stop")
    assert result["stale_events"] >= 1
    steps = result["handover_max_force_step_n"]
    assert set(steps) >= {"start", "stale", "resume", "stop"}, steps
    assert all(step <= MAX_STEP for step in steps.values()), steps


def test_the_feed_forward_lead_is_the_serial_backends_and_refused_out_of_range():
    """The lead comes from the backend: hoap2 (position-only wire) 12.5 ms by default, set by
    its --feed-forward-lead option; DART takes q'_ff itself (0)."""
    from hoapstack.hal.capabilities import PositionOnly, feed_forward_lead
    from hoapstack.hal.exceptions import HalError
    from hoapstack.hal.registry import backend_class, make_backend, make_config
    from hoapstack.runtime.sequence import SequenceConfig, SequenceError

    serial = make_backend("hoap2", port="loop://")
    assert isinstance(serial, PositionOnly) and feed_forward_lead(serial) == 0.0125
    assert feed_forward_lead(make_backend("hoap2", port="loop://", feed_forward_lead=0.0)) == 0
    assert not issubclass(backend_class("dart"), PositionOnly)
    assert feed_forward_lead(make_backend("mock")) == 0.0
    for bad in (-0.01, float("nan"), 1.0):
        with pytest.raises(HalError, match="feed_forward_lead"):
            make_config("hoap2", port="loop://", feed_forward_lead=bad)
        with pytest.raises(SequenceError, match="feed_forward_lead"):
            SequenceConfig(feed_forward_lead=bad)


def test_the_lead_is_a_hoap2_flag_of_deploy_and_refused_for_dart(capsys):
    """The backend option mechanism offers --feed-forward-lead; a backend without it refuses."""
    from hoapstack.cli import main

    assert main(["deploy", "--backend", "dart", "--policy", str(LEARNED),
                 "--feed-forward-lead", "0.01", "--no-record"]) != 0
    assert "--feed-forward-lead is not an option of backend 'dart'" in capsys.readouterr().err


def test_force_steps_see_a_lasting_jump_but_not_a_one_tick_contact_spike():
    """A sustained 27 N dip (the old start) counts whole; a single-tick 4 N spike does not."""
    from types import SimpleNamespace

    import numpy as np

    from hoapstack.deploy.nodes.handovers import ForceSteps

    def frames(totals):
        return [SimpleNamespace(sole_forces=np.full(8, f / 8)) for f in totals]

    jump = ForceSteps()
    jump.mark("start")
    for frame in frames([70.0] * 5 + [43.0] * 10):
        jump.see(frame)
    assert jump.summary()["start"] == pytest.approx(27.0)
    spike = ForceSteps()
    spike.mark("stop")
    for frame in frames([70.0] * 5 + [74.0] + [70.0] * 10):
        spike.see(frame)
    assert spike.summary()["stop"] == 0.0


def test_the_lead_flag_reaches_the_hoap2_backend_of_a_deploy_plan():
    from hoapstack.cli import build_parser
    from hoapstack.commands.deploy import _plan
    from hoapstack.hal.capabilities import feed_forward_lead
    from hoapstack.hal.registry import make_backend

    args = build_parser().parse_args(["deploy", "--backend", "hoap2", "--port", "loop://",
                                      "--policy", str(LEARNED), "--no-record",
                                      "--feed-forward-lead", "0.02"])
    options = _plan(args).robot.backend_options
    assert feed_forward_lead(make_backend("hoap2", **options)) == 0.02
