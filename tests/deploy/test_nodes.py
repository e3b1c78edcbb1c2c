"""The robot node, the policy node and ``hoapstack estop``/``status`` as separate processes.

Real Zenoh sessions on loopback, DART underneath. Every process is started through the
``procs`` fixture, which kills whatever still runs at teardown; every wait is bounded.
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

from hoapstack.constants import TICK
from hoapstack.deploy.bus import Bus, make_config
from hoapstack.deploy.messages import RobotState
from hoapstack.deploy.nodes.launch import free_port

ROOT = Path(__file__).resolve().parents[2]
LEARNED = ROOT / "examples" / "learned.npz"
CHILD = Path(__file__).with_name("nodes_child.py")

pytestmark = [pytest.mark.timeout(150), pytest.mark.skipif(not LEARNED.is_file(),
                                                           reason="no examples/learned.npz")]


class Proc:
    """A child process whose stdout is kept and whose stderr lines are time-stamped."""

    def __init__(self, argv: list[str]):
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(
            p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p))
        self.popen = subprocess.Popen(argv, env=env, stdin=subprocess.DEVNULL,
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.lines: list[tuple[float, str]] = []
        self._err = threading.Thread(target=self._read_err, daemon=True)
        self._err.start()

    def _read_err(self) -> None:
        assert self.popen.stderr is not None
        for line in self.popen.stderr:
            self.lines.append((time.time(), line.rstrip()))

    def wait_line(self, text: str, timeout: float) -> str | None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for _, line in list(self.lines):
                if text in line:
                    return line
            time.sleep(0.01)
        return None

    def summary(self, timeout: float = 90.0) -> dict:
        out, _ = self.popen.communicate(timeout=timeout)
        lines = [ln for ln in out.splitlines() if ln.startswith("{")]
        assert lines, f"no summary; exit {self.popen.returncode}; stderr: {self.lines[-5:]}"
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
    """``hoapstack eval --policy examples/learned.npz --runs 1 --spread 0``'s learned figure."""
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
            "--policy", str(LEARNED), "--backend", "dart", *args]


def nodes(procs, *robot_args: str, policy: bool = True) -> tuple[str, Proc, Proc | None]:
    ep = f"tcp/127.0.0.1:{free_port()}"
    robot = procs(deploy("robot", "--listen", ep, *robot_args))
    pol = procs(deploy("policy", "--no-listen", "--connect", ep)) if policy else None
    return ep, robot, pol


def wait_tick(ep: str, tick: int, timeout: float = 60.0) -> RobotState | None:
    """Watch the robot's state from a session of this process until ``tick`` is reached."""
    got: list[RobotState] = []
    with Bus(make_config(listen=[], connect=[ep]), "hoap2") as bus:
        bus.subscribe(bus.keys.state, RobotState, got.append)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if got and got[-1].tick >= tick:
                return got[-1]
            time.sleep(0.005)
    return None


def test_lockstep_equals_eval_and_bad_payloads_change_nothing(procs, eval_momentum, tmp_path):
    record = tmp_path / "bad.mcap"
    ep, robot, _ = nodes(procs, "--clock", "lockstep", "--record", str(record), policy=False)
    injector = procs([sys.executable, str(CHILD), "--connect", ep, "--lifetime", "60"])
    assert injector.wait_line("ready", 30) is not None  # the robot waits for a policy
    procs(deploy("policy", "--no-listen", "--connect", ep))
    out = robot.summary()
    injector.stop()
    # Each bad payload was rejected for its own reason, and none was acted on: the run is
    # eval's to the last digit (a 0.5 m/s or NaN command answering every tick would show).
    assert out["ball_momentum"] == pytest.approx(eval_momentum, abs=1e-9), (out, robot.lines)
    assert out["fell"] is False and out["stale_events"] == 0 and out["stopped_by"] is None
    assert out["commands_clipped"] == 0  # the learned policy stays inside the governor's bounds
    by = out["commands_rejected_by"]
    assert {"size", "version", "robot_id", "bounds", "not_finite"} <= set(by), by
    assert min(by[k] for k in ("version", "robot_id", "bounds", "not_finite")) >= 5
    assert out["estops_rejected_by"].get("robot_id", 0) >= 5  # another robot's stop
    assert out["commands_received"] == 28  # one per decision, t in [0.5, 1.9) s
    _rejections_and_status_recorded(record, out)


def _rejections_and_status_recorded(path: Path, out: dict) -> None:
    """The recording (read with mcap's reader and ROS 2 decoder) holds an event per payload
    rejected while it recorded, with its code and size, and the Status at 10 Hz."""
    import re

    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    rejected, status = [], []
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, message, msg in reader.iter_decoded_messages(["/rejected", "/status"]):
            (rejected if channel.topic == "/rejected" else status).append((message.log_time, msg))
    fields = [re.match(r"rejected (\w+) payload: code=(\w+) size=(\d+) bytes, (\d+) ", m.text)
              for _, m in rejected]
    assert rejected and all(fields), [m.text for _, m in rejected[:3]]
    codes = {(g[0], g[1]) for g in (f.groups() for f in fields if f)}
    by = out["commands_rejected_by"]
    assert {(w, c) for w, c in codes if w == "command"} == {("command", c) for c in by}
    assert ("estop", "robot_id") in codes
    sizes = {int(f.group(3)) for f in fields if f and f.group(2) == "size"}
    assert 11 in sizes  # b"\x00\x01\x00\x00garbage"
    counts = [int(f.group(4)) for f in fields if f and f.group(1) == "command"]
    assert counts == sorted(counts) and counts[-1] <= out["commands_rejected"]
    # ~10 Hz of robot clock while the controller ran (2.4 s), counters that only grow
    assert len(status) >= 20
    assert all(m.tick_rate > 0 and m.lifecycle == 2 for _, m in status[:-1])
    rej = [m.commands_rejected for _, m in status]
    assert rej == sorted(rej) and 0 < rej[-1] <= out["commands_rejected"]
    assert [m.seq for _, m in status] == sorted(m.seq for _, m in status)


def test_realtime_punches_and_holds_when_the_policy_is_killed(procs, eval_momentum):
    ep, robot, policy = nodes(procs)
    seen = wait_tick(ep, 1450)  # past the impact (about 1.40 s), well before t_end = 1.9 s
    assert seen is not None and seen.tick < 1800, seen
    assert policy is not None
    policy.popen.send_signal(signal.SIGKILL)
    out = robot.summary()
    why = (out, robot.lines[-8:])
    assert out["fell"] is False and out["ended_held"] is True, why
    assert out["stale_events"] >= 1, why  # the watchdog saw the stream go and held the CoM
    assert out["ball_momentum"] == pytest.approx(eval_momentum, rel=0.10), why
    assert out["commands_received"] >= 15
    assert out["latency_us_p50"] > 0 and out["overruns"] >= 0
    held = [p["detail"] for p in out["phases"] if p["phase"] == "stale"]
    assert any("holding the CoM where it is" in d for d in held), why


def test_estop_from_another_process_stops_within_50ms(procs):
    ep, robot, _ = nodes(procs, "--duration", "10", "--ramp", "0.5")  # the stop, not the ramp
    assert wait_tick(ep, 700, timeout=140) is not None  # a loaded machine: ~130 ticks/s
    status = procs([sys.executable, "-m", "hoapstack.cli", "status", "--connect", ep, "--json"])
    st = status.summary(30)
    # status links to the robot only (no gossip), which forwards no other peer's token
    assert st["nodes"] == ["robot"] and st["status"]["lifecycle"] == "active"
    estop = procs([sys.executable, "-m", "hoapstack.cli", "estop", "--connect", ep,
                   "--timeout", "10"])  # a loaded machine's bound; the figure is bench estop's
    assert estop.popen.wait(30) == 0, estop.lines  # acknowledged
    out = robot.summary()
    assert out["stopped_by"] == "estop" and out["fell"] is False, (out, robot.lines[-8:])
    # the joints held within one robot tick of the receipt, and the stop acknowledged
    assert out["estop_ticks"] is not None and out["estop_ticks"] <= 1, out
    assert out["estop_held_by"] in ("loop", "guard") and out["estops_acked"] == 1, out
    assert any("acknowledged" in line for _, line in estop.lines), estop.lines
    # the stop itself (hold, deactivate) takes under 50 ms of the robot's time; the wall
    # times (receipt -> the loop's notice, -> deactivated) are reported, not asserted: a
    # loaded 2-core machine runs the simulated robot slower than real time at moments (58 ms
    # from receipt to the loop's notice at load 13, while the hold came within a robot tick)
    assert out["estop_notice_ms"] is not None
    assert out["estop_stop_ticks"] is not None and out["estop_stop_ticks"] * 1e3 * TICK < 50
    assert out["estop_receipt_to_stop_ms"] >= out["estop_notice_ms"]
    assert out["t"] < 10.0  # stopped before its end


def test_policy_notices_the_robots_loss_and_picks_up_a_restarted_one(procs):
    # A frozen robot (SIGSTOP: its socket stays open) is the slow case: only the transport
    # lease (0.5 s here) tells. A killed one's socket closes and its token goes at once.
    ep, robot, _ = nodes(procs, "--duration", "20", "--lease", "0.5", policy=False)
    policy = procs(deploy("policy", "--no-listen", "--connect", ep, "--lease", "0.5"))
    assert wait_tick(ep, 600) is not None
    t_stop = time.time()
    robot.popen.send_signal(signal.SIGSTOP)
    line = policy.wait_line("lost", 5)
    assert line is not None, policy.lines[-5:]
    assert float(line.rsplit(" ", 1)[1]) - t_stop < 1.0
    robot.popen.send_signal(signal.SIGKILL)
    robot.popen.wait(10)
    again = procs(deploy("robot", "--listen", ep, "--duration", "0.8"))
    assert policy.wait_line("is back", 30) is not None
    out = again.summary()
    assert out["commands_received"] >= 4  # decisions at 0.50 ... 0.75 s answered


def test_both_roles_run_the_policy_node_at_a_lower_cpu_priority():
    """run_both's policy child gets --nice 5, and --nice lowers the process's priority."""
    import subprocess
    import sys

    from hoapstack.deploy.nodes.launch import POLICY_NICE, DeployPlan, node_argv

    argv = node_argv(DeployPlan(LEARNED, nice=POLICY_NICE), "policy")
    assert argv[argv.index("--nice") + 1] == "5"
    assert "--nice" not in node_argv(DeployPlan(LEARNED), "robot")
    code = ("import os; from hoapstack.deploy.nodes.launch import _lower_priority; "
            "before = os.nice(0); _lower_priority(3); print(os.nice(0) - before)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, check=True).stdout
    assert out.strip() == "3"
