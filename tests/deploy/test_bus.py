"""Real Zenoh sessions across processes, on loopback only.

The test's session listens on ``tcp/127.0.0.1:<free port>``; a child process
(``zenoh_child.py``) connects to it. Every child is killed and reaped in a fixture's
teardown, and every wait is bounded.
"""

from __future__ import annotations

import argparse
import importlib.util
import signal
import threading
import time
from pathlib import Path

import pytest

from hoapstack.deploy.bus import Bus, add_arguments, check_endpoint, config_from_args, make_config
from hoapstack.deploy.errors import BusConfigError, InvalidEndpoint, Reject
from hoapstack.deploy.messages import ComVelocityCommand, Status

_spec = importlib.util.spec_from_file_location("zenoh_child", Path(__file__).with_name(
    "zenoh_child.py"))
assert _spec and _spec.loader
child_script = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(child_script)

N = 200


@pytest.fixture
def endpoint() -> str:
    return f"tcp/127.0.0.1:{child_script.free_port()}"


@pytest.fixture
def bus(endpoint):
    with Bus(make_config(listen=[endpoint], lease=1.0), "test") as b:
        yield b


@pytest.fixture
def spawn(endpoint):
    """Start child processes connecting to the test's session; all killed at teardown."""
    procs = []

    def start(mode: str, *args: str):
        procs.append(child_script.spawn(mode, endpoint, *args, lifetime=30))
        return procs[-1]

    yield start
    for p in procs:
        child_script.stop(p)


@pytest.mark.timeout(60)
def test_commands_arrive_intact_and_bad_ones_are_rejected(bus, spawn):
    got, rejected, done = [], [], threading.Event()

    def on_reject(e):
        rejected.append(e)
        if len(rejected) == 2:
            done.set()

    bus.subscribe(bus.keys.cmd_com_velocity, ComVelocityCommand, got.append, on_reject)
    child = spawn("publish", "--count", str(N))
    assert done.wait(30), f"{len(got)} commands, {len(rejected)} rejections"
    assert child.wait(timeout=20) == 0
    assert [m.seq for m in got] == list(range(N))
    assert all(m.robot_id == "test" and m.velocity == pytest.approx(0.001 * (m.seq % 200) - 0.1)
               for m in got)
    assert [e.code for e in rejected] == [Reject.SIZE, Reject.ROBOT_ID]
    assert rejected[1].reason == "robot id 'other' is not 'test'"


@pytest.mark.timeout(60)
def test_a_killed_peers_token_disappears(bus, spawn, record_property):
    alive = bus.watch(bus.keys.alive_policies)
    key = "hoap/test/alive/policy/child"
    child = spawn("token")
    assert child.stdout.readline().strip() == "ready"
    assert alive.wait(lambda a: key in a, 20), "the child's token never appeared"
    t0 = time.monotonic()
    child.send_signal(signal.SIGKILL)
    # The kernel closes the killed child's socket, so Zenoh sees the link go at once
    # (measured well under 1 ms); the 1 s lease is only the backstop for a silent link.
    assert alive.wait(lambda a: key not in a, 1.0), "token still there after 1 s"
    record_property("token_lost_s", time.monotonic() - t0)
    assert alive.lost == 1


@pytest.mark.timeout(30)
def test_latest_keeps_only_the_newest(bus, command):
    sub = bus.latest("hoap/test/cmd/com_velocity", capacity=1)
    for i in range(5):
        bus.session.put("hoap/test/cmd/com_velocity", command(robot_id="test", seq=i).encode())
    deadline = time.monotonic() + 5
    sample = None
    while sample is None and time.monotonic() < deadline:
        sample = sub.try_recv()
        time.sleep(0.01)
    assert sample is not None
    assert ComVelocityCommand.decode(sample.payload.to_bytes()).seq == 4
    assert sub.try_recv() is None


@pytest.mark.timeout(30)
def test_status_queryable(bus, endpoint):
    status = Status("test", 3, 1.0, 2, 1, 999.0, 4, 0, 10, 1, 0, 0, 2)
    bus.serve_status(lambda: status)
    with Bus(make_config(listen=[], connect=[endpoint]), "test") as other:
        got = None
        for _ in range(20):  # until the route to the queryable is known
            got = other.query_status(timeout=1.0)
            if got is not None:
                break
        assert got == status


# --- configuration -------------------------------------------------------------------

def test_default_config_is_loopback_peer_without_scouting():
    c = make_config()
    assert c.get_json("mode") == '"peer"'
    assert c.get_json("scouting/multicast/enabled") == "false"
    assert c.get_json("scouting/gossip/enabled") == "false"
    assert c.get_json("listen/endpoints") == '["tcp/127.0.0.1:0"]'
    assert c.get_json("connect/endpoints") == "[]"


def test_arguments_override(tmp_path):
    p = argparse.ArgumentParser()
    add_arguments(p)
    c = config_from_args(p.parse_args(["--listen", "tcp/127.0.0.1:7500",
                                       "--connect", "tcp/127.0.0.1:7501"]))
    assert c.get_json("listen/endpoints") == '["tcp/127.0.0.1:7500"]'
    assert c.get_json("connect/endpoints") == '["tcp/127.0.0.1:7501"]'
    f = tmp_path / "z.json5"
    f.write_text('{mode: "client", connect: {endpoints: ["tcp/127.0.0.1:7600"]}}')
    c = config_from_args(p.parse_args(["--zenoh-config", str(f)]))
    assert c.get_json("mode") == '"client"'
    assert c.get_json("connect/endpoints") == '["tcp/127.0.0.1:7600"]'  # the file's, kept
    assert c.get_json("scouting/multicast/enabled") == "false"  # the project's, not Zenoh's
    assert c.get_json("listen/endpoints") == '["tcp/127.0.0.1:0"]'
    c = config_from_args(p.parse_args(["--zenoh-config", str(f), "--connect", "udp/localhost:1"]))
    assert c.get_json("connect/endpoints") == '["udp/localhost:1"]'


@pytest.mark.parametrize("bad", ["127.0.0.1:7447", "tcp/127.0.0.1", "tcp/127.0.0.1:abc",
                                 "tcp/127.0.0.1:70000", "serial/dev", "tcp/", "tcp/a b:1"])
def test_malformed_endpoints(bad):
    with pytest.raises(InvalidEndpoint, match="expected e.g. tcp/127.0.0.1:7447"):
        make_config(connect=[bad])


@pytest.mark.parametrize("good", ["tcp/127.0.0.1:7447", "udp/localhost:0", "tcp/[::1]:7447",
                                  "unixsock-stream//tmp/zenoh.sock"])
def test_good_endpoints(good):
    assert check_endpoint(good) == good


def test_a_bad_config_file(tmp_path):
    f = tmp_path / "z.json5"
    f.write_text("{bogus: 1}")
    with pytest.raises(BusConfigError, match="bogus"):
        make_config(config_file=f)
    with pytest.raises(BusConfigError):
        make_config(config_file=tmp_path / "missing.json5")


@pytest.mark.timeout(120)
def test_a_loop_that_never_blocks_still_lets_the_commands_in(bus, spawn):
    """The DART robot under the whole-body controller, lock-stepped at full speed, while a
    policy process streams 40 commands at 20 Hz: with the ``YieldGil`` hook each one
    gets in as it arrives. Without it the callbacks starve and the commands come in
    batches (measured in this test: median 300 ms late, up to 1.05 s); with it, 1-3 ms.
    The bound is on the median, 50 ms, far from both, so that a stall of the machine
    cannot fail it and a starved loop cannot pass it."""
    from hoapstack.deploy.nodes.inbox import Inbox, YieldGil
    from hoapstack.hal.dart.backend import DartBackend
    from hoapstack.runtime.loop import TickLoop
    from hoapstack.wholebody.controller import Controller

    inbox = Inbox()
    bus.subscribe(bus.keys.cmd_com_velocity, ComVelocityCommand, inbox.on_command,
                  inbox.on_command_rejected)
    robot = DartBackend()
    robot.configure()
    robot.activate()
    loop = TickLoop(robot, [YieldGil()])
    controller = Controller(robot.model)
    child = spawn("stream", "--count", "40")
    try:
        for _ in range(60_000):  # bounded: 60 s of robot time
            loop.tick(controller.tick)
            if child.poll() is not None:
                break
    finally:
        robot.close()
    assert child.returncode == 0
    late = sorted(inbox._latencies)  # receipt - stamp [s], one per command (same host)
    assert inbox.received == 40 and inbox.latest is not None and inbox.latest.seq == 40
    assert late[len(late) // 2] < 0.05, [round(x * 1e3, 1) for x in late]
