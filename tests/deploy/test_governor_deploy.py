"""The reference governor in the robot node: the worst valid command stream cannot topple it.

DART lock-stepped (the same run on a loaded machine), the robot node and a policy node
that sends +v_max along psi for the first half of the decisions and -v_max for the second
(``worst_stream_policy.py``), as separate processes on loopback. Unchecked, that stream
carries the CoM out of the support polygon within 0.7 s (issue 22). With the governor
the robot stands, its true CoM (read back from the run's MCAP recording) never leaves the
polygon, the CoM references the controller was given stay within the speed bound, and
the summary counts the clipped commands. (The learned policy, which stays inside the
governor's bounds, is eval's run to 1e-9 with nothing clipped:
``tests/deploy/test_nodes.py``.)
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hoapstack.deploy.nodes.launch import free_port
from hoapstack.wholebody.zmp import SupportPolygon

ROOT = Path(__file__).resolve().parents[2]
LEARNED = ROOT / "examples" / "learned.npz"
POLICY = Path(__file__).with_name("worst_stream_policy.py")
FEET = SupportPolygon(np.array([[-0.047, -0.07], [0.047, -0.07], [0.047, 0.07],
                                [-0.047, 0.07]]))
"""The double-support polygon of the crouched stance on DART (the controller's, world)."""

pytestmark = [pytest.mark.timeout(240), pytest.mark.skipif(not LEARNED.is_file(),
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


def _recorded(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """The true CoM x-y of every recorded tick, and the CoM reference velocity the
    controller was given on every controlled tick (mcap's reader, ROS 2 decoder)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    com, ref_v = [], []
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages(["/sensors", "/control"]):
            if channel.topic == "/sensors" and msg.has_truth:
                com.append(msg.com_true[:2])
            elif channel.topic == "/control" and msg.controlled:
                ref_v.append(msg.ref_velocity)
    return np.array(com), np.array(ref_v)


def test_the_worst_valid_stream_is_clipped_and_the_robot_stands(spawn, tmp_path):
    record = tmp_path / "worst.mcap"
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    robot = spawn([sys.executable, "-m", "hoapstack.cli", "deploy", "--role", "robot",
                   "--backend", "dart", "--clock", "lockstep", "--listen", endpoint,
                   "--policy", str(LEARNED), "--record", str(record), "--json"])
    policy = spawn([sys.executable, str(POLICY), "--connect", endpoint, "--policy",
                    str(LEARNED), "--lifetime", "200"])
    out, err = robot.communicate(timeout=200)
    policy.send_signal(signal.SIGTERM)
    _, policy_err = policy.communicate(timeout=20)
    lines = [ln for ln in out.splitlines() if ln.startswith("{")]
    assert robot.returncode == 0 and lines, f"robot exited {robot.returncode}: {err[-2000:]}"
    result = json.loads(lines[-1])
    assert "sent 28" in policy_err, policy_err[-1000:]  # every decision answered at 0.2 m/s

    assert result["fell"] is False and result["ended_held"], result
    assert result["commands_received"] == 28 and result["commands_rejected"] == 0
    assert result["commands_clipped"] >= 2, result  # forward and back both clipped
    assert result["governor_ticks_clipped"] > 100, result
    com, ref_v = _recorded(record)
    assert len(com) > 2000
    assert min(FEET.margin(c) for c in com) > 0.0  # the true CoM never left the polygon
    assert np.linalg.norm(ref_v, axis=1).max() <= 0.2 + 1e-12
