"""Secure by default (issue 22, item 1): real Zenoh sessions and nodes, on loopback only.

- a bus beyond loopback without TLS and access control is refused (exit code 2, a line that
  names the fix); ``--insecure`` starts it, warns, and the recording says so;
- a ``--zenoh-config`` file is merged over the project's defaults, not Zenoh's: a peer on
  loopback finds it neither by multicast nor by gossip scouting (with a control that is
  found, so that the scouting is shown to work here);
- ``hoapstack status`` lists no fake node;
- the two-host recipe of docs/deploy.md, as printed, on loopback.

Multicast is only ever sent on ``lo`` (every session that scouts names it), and a listener on
``0.0.0.0`` is only connected to from 127.0.0.1. Every process is reaped in a fixture.
"""

from __future__ import annotations

import json
import logging
import os
import re
import shlex
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import zenoh

from hoapstack.cli import main
from hoapstack.deploy.bus import Bus
from hoapstack.deploy.errors import InsecureBus
from hoapstack.deploy.zenoh_config import effective_config, exposure, make_config

ROOT = Path(__file__).resolve().parents[2]
LEARNED = ROOT / "examples" / "learned.npz"
CLI = [sys.executable, "-m", "hoapstack.cli"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def plain(listen: list[str], connect: list[str] = (), *, gossip: bool | None = False,
          multicast: bool = False) -> zenoh.Config:
    """A bare Zenoh config for the test's own peers; ``gossip=None`` leaves Zenoh's default.
    Multicast, when on, is on ``lo`` only."""
    c = zenoh.Config()
    c.insert_json5("mode", '"peer"')
    c.insert_json5("listen/endpoints", json.dumps(listen))
    c.insert_json5("connect/endpoints", json.dumps(list(connect)))
    c.insert_json5("scouting/multicast/enabled", json.dumps(multicast))
    c.insert_json5("scouting/multicast/interface", '"lo"')
    if gossip is not None:
        c.insert_json5("scouting/gossip/enabled", json.dumps(gossip))
    return c


def loopback() -> str:
    return f"tcp/127.0.0.1:{free_port()}"


@pytest.fixture
def sessions():
    """``open(config)``: a Zenoh session closed at teardown."""
    opened: list[zenoh.Session] = []

    def open_(config: zenoh.Config) -> zenoh.Session:
        opened.append(zenoh.open(config))
        return opened[-1]

    yield open_
    for s in opened:
        s.close()


def wait_for(predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return predicate()


# ---- refused, unless --insecure ------------------------------------------------------

@pytest.mark.parametrize(("argv", "exposed"), [
    (["deploy", "--role", "robot", "--backend", "dart", "--listen", "tcp/0.0.0.0:7447"],
     "listen tcp/0.0.0.0:7447 (plain tcp)"),
    (["deploy", "--role", "both", "--backend", "dart", "--listen", "tcp/[::]:7447"],
     "listen tcp/[::]:7447 (plain tcp)"),
    (["deploy", "--role", "policy", "--connect", "tcp/192.168.1.10:7447"],
     "connect tcp/192.168.1.10:7447 (plain tcp)"),
    (["deploy", "--role", "robot", "--backend", "dart", "--listen", "tls/192.168.1.10:7447"],
     "listen tls/192.168.1.10:7447 (no mutual TLS, no access control)"),
    (["deploy", "--role", "robot", "--backend", "dart", "--scouting"],
     "multicast scouting on auto"),
    (["status", "--connect", "udp/robot.lab:7447"], "connect udp/robot.lab:7447 (plain udp)"),
    (["estop", "--connect", "tcp/10.0.0.2:7447"], "connect tcp/10.0.0.2:7447 (plain tcp)"),
])
def test_a_bus_beyond_loopback_without_tls_is_refused(argv, exposed, capsys):
    """Refused before any session opens (nothing is bound or sent), in one line."""
    if argv[0] == "deploy":
        argv = [*argv, "--policy", str(LEARNED), "--no-record"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith("error: refusing a bus beyond loopback"), err
    assert "hoapstack certs" in err and "--zenoh-config" in err and "--insecure" in err
    assert exposed in err, err


def test_the_real_cli_exits_2_naming_the_fix():
    """The installed entry point, as a user runs it, on the machine's every interface."""
    out = subprocess.run([*CLI, "deploy", "--role", "robot", "--backend", "dart", "--policy",
                          str(LEARNED), "--listen", f"tcp/0.0.0.0:{free_port()}"],
                         capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)
    assert out.returncode == 2, out.stderr
    assert "(plain tcp)" in out.stderr and "hoapstack certs" in out.stderr
    assert "Traceback" not in out.stderr


def test_exposure_names_what_is_missing(tmp_path):
    from hoapstack.deploy.security.bundle import write_lab
    from hoapstack.deploy.security.config import Lab

    assert exposure(effective_config()) == []
    assert exposure(effective_config(listen=["tcp/[::1]:0", "tcp/localhost:0",
                                             "unixsock-stream//tmp/z.sock"])) == []
    assert exposure(effective_config(listen=["tls/0.0.0.0:7447"])) == [
        "listen tls/0.0.0.0:7447 (no mutual TLS, no access control)"]
    assert exposure(zenoh.Config()) != []  # Zenoh's own defaults: every interface, multicast
    w = write_lab(tmp_path, Lab("hoap2"), robot_listen=["tls/192.168.1.10:7447"])
    for _, folder in w.nodes.values():  # the configs of `hoapstack certs` pass as they are
        assert exposure(effective_config(config_file=folder / "zenoh.json5")) == []
    robot = w.nodes["robot.hoap2"][1] / "zenoh.json5"
    with pytest.raises(InsecureBus, match="no access control"):  # TLS alone is not enough
        config = json.loads(robot.read_text())
        del config["access_control"]
        (tmp_path / "no-acl.json5").write_text(json.dumps(config))
        make_config(config_file=tmp_path / "no-acl.json5")


def test_insecure_logs_a_warning_each_time(caplog):
    with caplog.at_level(logging.WARNING, logger="hoapstack.deploy.zenoh_config"):
        for _ in range(2):
            make_config(listen=["tcp/0.0.0.0:0"], insecure=True)
    warned = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warned) == 2 and all("INSECURE" in w and "tcp/0.0.0.0:0" in w for w in warned)


def _metadata(path: Path) -> dict[str, dict[str, str]]:
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}


@pytest.mark.timeout(600)
def test_insecure_deploy_starts_warns_and_is_recorded_insecure(tmp_path):
    """``--insecure`` on every interface: both nodes start (the policy over 127.0.0.1), the
    run ends held, each node warned, and the recording's metadata says insecure."""
    port = free_port()
    record = tmp_path / "run.mcap"
    out = subprocess.run([*CLI, "deploy", "--json", "--backend", "dart", "--clock", "lockstep",
                          "--policy", str(LEARNED), "--duration", "0.3", "--ramp", "0.5",
                          "--listen", f"tcp/0.0.0.0:{port}", "--insecure",
                          "--record", str(record)],
                         capture_output=True, text=True, timeout=580, stdin=subprocess.DEVNULL,
                         cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-2000:]
    result = json.loads([ln for ln in out.stdout.splitlines() if ln.startswith("{")][-1])
    assert result["fell"] is False and result["ended_held"] is True, result
    warned = [ln for ln in out.stderr.splitlines() if ln.startswith("INSECURE (--insecure)")]
    assert len(warned) == 2, out.stderr[-2000:]  # the robot node's start and the policy's
    assert any(f"listen tcp/0.0.0.0:{port} (plain tcp)" in w for w in warned), warned
    bus = json.loads(_metadata(record)["configuration"]["bus"])
    assert bus["insecure"] is True
    assert bus["exposed"] == [f"listen tcp/0.0.0.0:{port} (plain tcp)"]
    assert bus["zenoh_config"]["listen"]["endpoints"] == [f"tcp/0.0.0.0:{port}"]


# ---- a config file over the project's defaults ------------------------------------------

ONE_KEY = '{scouting: {multicast: {interface: "lo"}}}  // the one key this file sets\n'


def test_a_one_key_file_gets_the_projects_defaults_for_everything_else(tmp_path):
    f = tmp_path / "one.json5"
    f.write_text(ONE_KEY)
    c = make_config(config_file=f)
    get = lambda key: json.loads(c.get_json(key))  # noqa: E731
    assert get("scouting/multicast/interface") == "lo"  # the file's
    assert get("mode") == "peer"
    assert get("listen/endpoints") == ["tcp/127.0.0.1:0"]
    assert get("connect/endpoints") == []
    assert get("scouting/multicast/enabled") is False
    assert get("scouting/gossip/enabled") is False
    assert get("scouting/multicast/autoconnect") == []
    assert get("scouting/gossip/autoconnect") == []
    # What the file says explicitly is kept, even where it differs from the defaults.
    f.write_text('{scouting: {gossip: {enabled: true}}, listen: {endpoints: ["tcp/[::1]:0"]}}')
    c = make_config(config_file=f)
    assert c.get_json("scouting/gossip/enabled") == "true"
    assert c.get_json("listen/endpoints") == '["tcp/[::1]:0"]'
    assert c.get_json("scouting/multicast/enabled") == "false"


@pytest.mark.timeout(60)
def test_a_one_key_file_node_is_not_found_by_multicast_scouting(tmp_path, sessions):
    """The file names the multicast interface (lo) and nothing else. Were Zenoh's defaults
    under it, multicast scouting would be on, on lo, and the probe would find the node; a
    control session with multicast on is found, so the probe works here."""
    f = tmp_path / "one.json5"
    f.write_text(ONE_KEY)
    with Bus(make_config(config_file=f), "test") as node:
        control = sessions(plain([loopback()], multicast=True))
        found: set[str] = set()
        scout = zenoh.scout(lambda hello: found.add(str(hello.zid)), what="peer|router",
                            config=plain([], multicast=True))
        try:
            assert wait_for(lambda: str(control.zid()) in found, 20), "multicast: no control"
            time.sleep(1.0)  # a few more scout rounds
        finally:
            scout.stop()
        assert str(node.session.zid()) not in found
        assert node.description["insecure"] is False and node.description["exposed"] == []


@pytest.mark.timeout(60)
def test_a_one_key_file_node_does_not_gossip(tmp_path, sessions):
    """Node and control link to a hub; a gossiping peer links to the hub too. Gossip links
    it to the control (Zenoh's default gossip), never to the node (whose file leaves gossip
    to the project's default, off): neither side dials the other."""
    f = tmp_path / "one.json5"
    f.write_text(ONE_KEY)
    hub_ep = loopback()
    hub = sessions(plain([hub_ep], gossip=None))
    with Bus(make_config(config_file=f, connect=[hub_ep]), "test") as node:
        control = sessions(plain([loopback()], [hub_ep], gossip=None))
        assert wait_for(lambda: len(list(hub.info.peers_zid())) == 2, 10)
        peer = sessions(plain([loopback()], [hub_ep], gossip=None))
        assert wait_for(lambda: control.zid() in list(peer.info.peers_zid()), 20), \
            "gossip: the control was never linked"
        time.sleep(1.0)
        assert node.session.zid() not in list(peer.info.peers_zid())
        assert peer.zid() not in list(node.session.info.peers_zid())


# ---- hoapstack status ------------------------------------------------------------------

@pytest.mark.timeout(60)
def test_status_lists_no_fake_node(sessions, capsys):
    """A fake policy peer with Zenoh's default gossip, on the robot's bus: status shows the
    robot and its status, not the fake (which gossip used to link to status directly)."""
    from hoapstack.deploy.messages import Status

    ep = loopback()
    with Bus(make_config(listen=[ep]), "test") as robot:
        token = robot.token(robot.keys.alive_robot)
        robot.serve_status(lambda: Status("test", 1, 0.0, 2, 1, 1000.0, 0, 0, 0, 0, 0, 0, 0))
        fake = sessions(plain([loopback()], [ep], gossip=None))
        fake_token = fake.liveliness().declare_token("hoap/test/alive/policy/fake")
        assert wait_for(lambda: len(list(robot.session.info.peers_zid())) == 1, 10)
        assert main(["status", "--robot-id", "test", "--connect", ep, "--wait", "1.5",
                     "--json"]) == 0
        result = json.loads(capsys.readouterr().out)
        del token, fake_token
    assert result["nodes"] == ["robot"], result
    assert result["status"] is not None and result["status"]["lifecycle"] == "active"


@pytest.mark.timeout(60)
def test_status_names_a_session_that_is_not_the_robot(sessions, capsys):
    """A status client linked to a fake peer as well (a wrong endpoint given): the fake's
    status reply is never shown as the robot's, its session is named, and status exits 1."""
    from hoapstack.deploy.messages import Status

    ep, fake_ep = loopback(), loopback()
    with Bus(make_config(listen=[ep]), "test") as robot:
        robot.serve_status(lambda: Status("test", 1, 0.0, 2, 1, 1000.0, 0, 0, 0, 0, 0, 0, 0))
        fake = sessions(plain([fake_ep]))
        fake_status = Status("test", 1, 0.0, 4, 0, 1.0, 0, 0, 0, 0, 0, 0, 0).encode()
        key = robot.keys.status
        fake.declare_queryable(key, lambda q: q.reply(key, fake_status))
        assert main(["status", "--robot-id", "test", "--connect", ep, "--connect", fake_ep,
                     "--robot-session", str(robot.session.zid()), "--wait", "1.5",
                     "--json"]) == 1
        result = json.loads(capsys.readouterr().out)
    assert result["other_repliers"] == [str(fake.zid())], result
    assert result["status"] is not None and result["status"]["lifecycle"] == "active", result


# ---- the documented two-host recipe ----------------------------------------------------

def recipe_lines() -> list[str]:
    """The commands of docs/deploy.md's two-host recipe, continuation lines joined."""
    text = (ROOT / "docs" / "deploy.md").read_text()
    block = text.split("<!-- two-host recipe -->")[1].split("<!-- end two-host recipe -->")[0]
    joined = re.sub(r"\\\n\s*", "", block)
    return [ln.split("$", 1)[1].strip() for ln in joined.splitlines() if "$" in ln]


def on_loopback(line: str, port: int) -> list[str]:
    """One recipe line for this host: the robot at 127.0.0.1:<port>, DART for the serial
    robot, the example policy; everything else as printed."""
    line = (line.replace("<robot-ip>", "127.0.0.1").replace(":7447", f":{port}")
            .replace("--backend hoap2 --port /dev/ttyUSB0", "--backend dart"))
    argv = shlex.split(line)
    assert argv[0] == "hoapstack"
    return [*CLI, *[str(LEARNED) if a == "learned.npz" else a for a in argv[1:]]]


def wait_tick(config: Path, tick: int, robot: subprocess.Popen, timeout: float = 400) -> bool:
    """Whether the robot's state reaches ``tick`` while it runs, read over ``config``."""
    from hoapstack.deploy.messages import RobotState

    ticks = [0]
    with Bus(make_config(config_file=config), "hoap2") as bus:
        bus.subscribe(bus.keys.state, RobotState, lambda m: ticks.append(m.tick))
        return wait_for(lambda: ticks[-1] >= tick or robot.poll() is not None, timeout) and \
            ticks[-1] >= tick


@pytest.mark.timeout(600)
def test_the_two_host_recipe_works_as_printed_on_loopback(tmp_path, reap):
    lines = recipe_lines()
    assert [ln.split()[1] for ln in lines] == ["certs", "deploy", "deploy", "status", "estop"]
    port = free_port()
    certs, robot_cmd, policy_cmd, status_cmd, estop_cmd = (on_loopback(ln, port) for ln in lines)
    kw = {"cwd": tmp_path, "stdin": subprocess.DEVNULL, "text": True, "timeout": 120}
    made = subprocess.run(certs, capture_output=True, **kw)
    assert made.returncode == 0, made.stderr
    popen = {"cwd": tmp_path, "stdin": subprocess.DEVNULL, "stdout": subprocess.PIPE,
             "stderr": subprocess.PIPE, "text": True}
    procs = [subprocess.Popen(robot_cmd, **popen)]
    try:
        procs.append(subprocess.Popen(policy_cmd, **popen))
        # past the task's start, the policy's commands tracked (watched as the operator)
        operator = tmp_path / "lab-certs" / "operator.hoap2.operator" / "zenoh.json5"
        assert wait_tick(operator, 700, procs[0]), procs[0].communicate()[1][-2000:]
        status = subprocess.run(status_cmd, capture_output=True, **kw).stdout
        assert "live nodes: robot" in status and "lifecycle: active" in status, status
        assert "mode: tracking" in status, status
        stop = subprocess.run(estop_cmd, capture_output=True, **kw)
        assert stop.returncode == 0, stop.stderr
        out, err = procs[0].communicate(timeout=120)
        procs[1].send_signal(signal.SIGINT)
        procs[1].communicate(timeout=30)
    finally:
        reap(procs)
    summary = dict(ln.split(": ", 1) for ln in out.splitlines() if ": " in ln)
    assert summary.get("stopped_by") == "estop" and summary.get("fell") == "False", (out, err)
    assert int(summary["commands_received"]) > 0, out
    # the run was recorded (runs/ under the working directory), over mutual TLS and the ACL
    (record,) = (tmp_path / "runs").glob("*.mcap")
    bus = json.loads(_metadata(record)["configuration"]["bus"])
    assert bus["insecure"] is False and bus["exposed"] == []
    zc = bus["zenoh_config"]
    assert zc["listen"]["endpoints"] == [f"tls/127.0.0.1:{port}"]
    assert zc["transport"]["link"]["tls"]["enable_mtls"] is True
    assert zc["access_control"]["enabled"] is True
    assert zc["access_control"]["default_permission"] == "deny"
    assert os.path.isabs(zc["transport"]["link"]["tls"]["root_ca_certificate"])
