"""The e-stop end to end: held within a tick of receipt, acknowledged to ``hoapstack estop``,
held by the guard while the loop is stalled, sent to the device as its ESTOP frame, and
unacknowledged (exit 1) for a certificate the ACL does not name.

Real parts: robot nodes in their own processes (DART, or the serial backend against
``hoapstack emulate`` on a pty), Zenoh on loopback (plain, or mutual TLS with the ACL of
``hoapstack certs``), MCAP recordings read back. Every process is started through a fixture
that kills it at teardown; every wait is bounded. The e-stop's figures in robot ticks come
from the robot's summary; the wall-clock ones are ``hoapstack bench estop``'s.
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

import numpy as np
import pytest

from hoapstack.constants import TICK
from hoapstack.deploy.nodes.launch import free_port
from hoapstack.hal.emulator.process import EmulatorProcess

ROOT = Path(__file__).resolve().parents[2]
LEARNED = ROOT / "examples" / "learned.npz"
STALL = Path(__file__).with_name("stall_child.py")
RAMP = "0.3"  # [s] a short start-up ramp: the tests are about the stop
ACK_WAIT = "10"  # the CLI's --timeout on a loaded 2-core machine (default 0.5 s)

pytestmark = [pytest.mark.timeout(240), pytest.mark.skipif(not LEARNED.is_file(),
                                                           reason="no examples/learned.npz")]


class Proc:
    """A child process (own process group) whose stderr lines are kept as they come."""

    def __init__(self, argv: list[str], cwd: Path | None = None):
        self.popen = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                      stderr=subprocess.PIPE, text=True, cwd=cwd,
                                      start_new_session=True)
        self.lines: list[str] = []
        threading.Thread(target=self._read_err, daemon=True).start()

    def _read_err(self) -> None:
        assert self.popen.stderr is not None
        for line in self.popen.stderr:
            self.lines.append(line.rstrip())

    def wait_line(self, text: str, timeout: float) -> str | None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and self.popen.poll() is None:
            for line in list(self.lines):
                if text in line:
                    return line
            time.sleep(0.01)
        return next((ln for ln in self.lines if text in ln), None)

    def summary(self, timeout: float = 120.0) -> dict:
        out, _ = self.popen.communicate(timeout=timeout)
        lines = [ln for ln in out.splitlines() if ln.startswith("{")]
        assert lines, f"no summary; exit {self.popen.returncode}; stderr: {self.lines[-8:]}"
        return json.loads(lines[-1])

    def stop(self) -> None:
        if self.popen.poll() is None:
            os.killpg(self.popen.pid, signal.SIGKILL)
        try:
            self.popen.communicate(timeout=10)
        except (ValueError, subprocess.TimeoutExpired):
            pass


@pytest.fixture
def procs():
    """Start processes with ``procs(argv)``; all are killed and reaped at teardown."""
    started: list[Proc] = []

    def start(argv: list[str], cwd: Path | None = None) -> Proc:
        started.append(Proc(argv, cwd))
        return started[-1]

    try:
        yield start
    finally:
        for p in started:
            p.stop()


def robot_argv(*args: str) -> list[str]:
    return [sys.executable, "-m", "hoapstack.cli", "deploy", "--role", "robot", "--json",
            "--yes", "--policy", str(LEARNED), "--ramp", RAMP, "--duration", "10", *args]


def estop(*args: str) -> subprocess.CompletedProcess:
    """``hoapstack estop`` to its end (bounded)."""
    return subprocess.run([sys.executable, "-m", "hoapstack.cli", "estop", "--timeout",
                           ACK_WAIT, *args], capture_output=True, text=True, timeout=90)


def _applied_targets(path: Path) -> list[tuple[float, np.ndarray]]:
    """(robot clock, target applied) of every recorded tick, read back with mcap's reader."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [(m.t, np.array(m.target_applied))
                for _, _, _, m in reader.iter_decoded_messages(["/joints"])]


def test_a_stalled_loop_is_held_by_the_guard_and_acknowledged(procs, tmp_path):
    """The loop hangs right after robot tick 900 (between two backend calls) until the test
    lets it go; the stop sent meanwhile is acted on by the guard at that very tick and
    acknowledged while the loop still hangs, and every target applied from then on is the
    held one: the robot stands."""
    record, ep = tmp_path / "stall.mcap", f"tcp/127.0.0.1:{free_port()}"
    release = tmp_path / "release"
    robot = procs([sys.executable, str(STALL), "900", str(release), *robot_argv(
        "--backend", "dart-stall", "--listen", ep, "--record", str(record))[4:]])
    assert robot.wait_line("stalled at 900", 150) is not None, robot.lines[-8:]
    done = estop("--connect", ep)
    release.touch()  # only now may the loop go on
    assert done.returncode == 0, done.stderr
    assert "held by the guard" in done.stderr, done.stderr
    out = robot.summary()
    assert out["stopped_by"] == "estop" and out["fell"] is False, (out, robot.lines[-8:])
    assert out["estop_held_by"] == "guard" and out["estops_acked"] == 1
    assert out["estop_held_tick"] == 900 and out["estop_ticks"] == 0, out
    rows = [(t, q) for t, q in _applied_targets(record) if t >= 900 * TICK - 1e-9]
    assert len(rows) >= round(0.01 / TICK), len(rows)  # stop_hold's ticks, all held
    assert all(np.array_equal(q, rows[0][1]) for _, q in rows)


@pytest.fixture
def emulator(tmp_path):
    """The emulator with the DART plant on a pty; stopped (SIGTERM, then SIGKILL) at teardown."""
    emu = EmulatorProcess(tmp_path / "hoap2", plant="dart")
    try:
        emu.start()
        yield emu
    finally:
        emu.stop()


def test_estop_reaches_the_device_through_the_emulator(procs, emulator):
    """``--backend hoap2`` (the no-ball path) against ``hoapstack emulate``: the stop is held
    within a tick, the device gets one ESTOP frame (servos off, its stop latched), the robot
    is deactivated 10 ms of robot clock after the stop (not the graceful 0.7 s) and stands
    (the plant's ground truth)."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    robot = procs(robot_argv("--backend", "hoap2", "--port", str(emulator.link), "--deadline",
                             "0.2", "--listen", ep))
    assert robot.wait_line("phase start", 150) is not None, robot.lines[-8:]  # the take-over
    done = estop("--connect", ep)
    assert done.returncode == 0, done.stderr
    out = robot.summary()
    emulator.stop()
    device = json.loads(emulator.stdout.strip().splitlines()[-1])
    assert out["stopped_by"] == "estop" and out["fault"] is None, (out, robot.lines[-8:])
    assert out["estop_ticks"] is not None and out["estop_ticks"] <= 1, out
    assert len(device["estop_times"]) == 1, device["estop_times"]
    assert device["device"]["estop"] is True and device["device"]["servo_on"] is False
    phases = {p["phase"]: p["t"] for p in out["phases"]}
    assert "held" not in phases  # not the graceful stop
    assert phases["done"] - phases["stop"] <= 0.02, out["phases"]
    truth, start = device["truth"], device["start_truth"]
    assert {"l_foot", "r_foot"} <= set(truth["contacts"]), truth
    assert abs(truth["torso_pose"][2] - start["torso_pose"][2]) < 0.01


def _rogue_config(lab: Path, robot_id: str, out: Path) -> Path:
    """The operator's config with a certificate of the lab CA whose CN the ACL does not name."""
    from hoapstack.deploy.security.certs import load_ca, make_node

    ca = load_ca(lab / "ca" / "ca.pem", lab / "ca" / "ca.key")
    rogue = make_node(ca, f"operator.{robot_id}.rogue")
    (out / "r.pem").write_bytes(rogue.cert_pem())
    (out / "r.key").write_bytes(rogue.key_pem())
    config = json.loads((lab / f"operator.{robot_id}.operator" / "zenoh.json5").read_text())
    tls = config["transport"]["link"]["tls"]
    for side in ("listen", "connect"):
        tls[f"{side}_certificate"], tls[f"{side}_private_key"] = str(out / "r.pem"), str(
            out / "r.key")
    path = out / "rogue.json5"
    path.write_text(json.dumps(config))
    return path


def test_under_tls_an_unlisted_certificate_gets_no_ack(procs, tmp_path):
    """Mutual TLS and the ACL of ``hoapstack certs``: a stop signed by the lab CA under a CN
    the ACL does not name is dropped, unacknowledged, and ``hoapstack estop`` exits 1 saying
    why; the robot runs on, and the operator's stop is then acknowledged and ends the run."""
    from hoapstack.deploy.security.bundle import write_lab
    from hoapstack.deploy.security.config import Lab

    robot_id = "hoap2"
    write_lab(tmp_path, Lab(robot_id), robot_listen=[f"tls/127.0.0.1:{free_port()}"])
    robot = procs(robot_argv("--backend", "dart", "--no-record", "--zenoh-config",
                             str(tmp_path / f"robot.{robot_id}" / "zenoh.json5")), cwd=tmp_path)
    assert robot.wait_line("phase ramp", 150) is not None, robot.lines[-8:]
    rogue = estop("--zenoh-config", str(_rogue_config(tmp_path, robot_id, tmp_path)),
                  "--timeout", "2")
    assert rogue.returncode == 1, rogue.stderr
    assert "no acknowledgement from robot 'hoap2' within 2 s" in rogue.stderr
    assert "dropped by the ACL" in rogue.stderr
    assert robot.popen.poll() is None  # the robot did not stop
    operator = estop("--zenoh-config",
                     str(tmp_path / f"operator.{robot_id}.operator" / "zenoh.json5"))
    assert operator.returncode == 0, operator.stderr
    out = robot.summary()
    assert out["stopped_by"] == "estop" and out["estops_acked"] == 1, out
    assert out["estops_rejected_by"] == {}  # the rogue's never reached the robot's code


def test_estop_stops_a_played_joint_trajectory(procs):
    """The playback path (a served joint trajectory, no controller): the stop is held within
    a tick of its receipt, acknowledged, and the run ends held and standing."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    robot = procs(robot_argv("--backend", "dart", "--clock", "lockstep", "--no-record",
                             "--listen", ep))
    procs([sys.executable, "-m", "hoapstack.cli", "deploy", "--role", "policy", "--policy",
           str(LEARNED), "--mode", "joint-trajectory", "--no-listen", "--connect", ep])
    assert robot.wait_line("playing a joint trajectory", 150) is not None, robot.lines[-8:]
    done = estop("--connect", ep)
    assert done.returncode == 0, done.stderr
    out = robot.summary()
    assert out["mode"] == "joint-trajectory" and out["stopped_by"] == "estop", out
    assert out["estop_ticks"] is not None and out["estop_ticks"] <= 1, out
    assert out["estops_acked"] == 1 and out["fell"] is False and out["t"] < 10.0, out
