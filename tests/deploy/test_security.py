"""Mutual TLS and access control on loopback: who may connect, who may command the robot.

The robot node runs in a child process (this file, run as a script), with the config that
``hoapstack certs`` writes; it prints one line per valid message it receives. The peers are
sessions of the test process, each with its own certificate (or none). Every wait is
bounded and the child is killed and reaped in the fixture's teardown.
"""

from __future__ import annotations

import argparse
import copy
import datetime as dt
import json
import os
import queue
import signal
import socket
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import zenoh

ROBOT = "test"
HERE = Path(__file__).resolve()
ROOT = HERE.parents[2]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def fetch_trajectory(bus, source: str, say) -> None:
    """Fetch a served joint trajectory as the robot node does (``TrajectoryPlayer.fetch``),
    check it against the joint limits, and say what came: none, refused or accepted."""
    from types import SimpleNamespace

    from hoapstack.deploy.nodes.playback import TrajectoryPlayer
    from hoapstack.deploy.trajectory import TrajectoryRefused, check_trajectory
    from hoapstack.model import Hoap2Model

    player = TrajectoryPlayer(SimpleNamespace(wire=SimpleNamespace(bus=bus)))  # type: ignore[arg-type]
    if not player.fetch(timeout=3.0):
        say("trajectory", source, "none")
        return
    if player.refused is not None or player.q is None:
        say("trajectory", source, "refused")
        return
    m = Hoap2Model()
    try:
        check_trajectory(player.q, tuple(m.joint_names), m.lower, m.upper, m.velocity_limit)
    except TrajectoryRefused:
        say("trajectory", source, "refused")
        return
    say("trajectory", source, "accepted", len(player.q))


def robot_main(config: str, lifetime: float) -> int:
    """The robot node: report valid commands, e-stops and policy tokens; publish state.
    An e-stop whose source starts with ``fetch`` also fetches a joint trajectory (off
    Zenoh's thread) and reports it."""
    from hoapstack.deploy.bus import Bus, make_config
    from hoapstack.deploy.messages import ComVelocityCommand, EStop, RobotState

    signal.alarm(int(lifetime) + 1)  # never outlive the test, whatever happens
    lock = threading.Lock()

    def say(*words: object) -> None:
        with lock:  # callbacks run on several Zenoh threads: one whole line at a time
            print(*words, flush=True)

    with Bus(make_config(config_file=config), ROBOT) as bus:
        k = bus.keys

        def on_estop(source: str) -> None:
            say("estop", source)
            if source.startswith("fetch"):
                threading.Thread(target=fetch_trajectory, args=(bus, source, say),
                                 daemon=True).start()

        subs = [bus.subscribe(k.cmd_com_velocity, ComVelocityCommand,
                              lambda m: say("cmd", m.seq)),
                bus.subscribe(k.estop, EStop, lambda m: on_estop(m.source))]
        alive = bus.watch(k.alive_policies, lambda key, up: up and say("alive", key))
        token = bus.token(k.alive_robot)  # kept: dropping it undeclares it
        state = bus.publisher(k.state, RobotState)
        say("ready")
        t0 = time.monotonic()
        while time.monotonic() - t0 < lifetime:
            state.put(RobotState(ROBOT, 0, time.time(), 0.0, 0, (0.0,) * 3, (0.0,) * 3,
                                 (0.0,) * 2, (0.0,) * 21, 0, 2, 0).encode())
            time.sleep(0.05)
        del subs, alive, token
    return 0


class Child:
    """The robot process and a queue of the lines it printed."""

    def __init__(self, config: Path, lifetime: float = 50.0):
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(
            p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p))
        self.proc = subprocess.Popen([sys.executable, str(HERE), "robot", str(config),
                                      str(lifetime)], env=env, stdin=subprocess.DEVNULL,
                                     stdout=subprocess.PIPE, text=True)
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout
        for line in self.proc.stdout:
            self.lines.put(line.strip())

    def expect(self, line: str, timeout: float = 5.0) -> bool:
        """Wait (bounded) until the robot printed ``line``; everything read is kept."""
        if line in self.seen:
            return True
        deadline = time.monotonic() + timeout
        while (left := deadline - time.monotonic()) > 0:
            try:
                got = self.lines.get(timeout=left)
            except queue.Empty:
                break
            self.seen.append(got)
            if got == line:
                return True
        return False

    def drain(self, quiet: float = 0.3) -> list[str]:
        """Everything printed so far, after ``quiet`` [s] more."""
        self.expect("\0never", quiet)
        return self.seen

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(timeout=10)


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    """A lab written by ``write_lab``: the robot listens on a free loopback TLS port."""
    from hoapstack.deploy.security.bundle import write_lab
    from hoapstack.deploy.security.config import Lab

    out = tmp_path_factory.mktemp("lab")
    endpoint = f"tls/127.0.0.1:{free_port()}"
    write_lab(out, Lab(ROBOT), robot_listen=[endpoint])
    return out, endpoint


@pytest.fixture(scope="module")
def robot(lab):
    out, _ = lab
    child = Child(out / f"robot.{ROBOT}" / "zenoh.json5")
    try:
        assert child.expect("ready", 20), "the robot node did not start"
        yield child
    finally:
        child.stop()


def peer_config(path: Path, *, open_timeout_ms: int | None = None, **tls) -> zenoh.Config:
    """A node's written config with TLS settings replaced (``None`` removes one)."""
    config = json.loads(path.read_text())
    section = config["transport"]["link"]["tls"]
    for key, value in tls.items():
        if value is None:
            section.pop(key, None)
        else:
            section[key] = value
    if open_timeout_ms is not None:  # fail the open instead of retrying in the background
        config["connect"].update(timeout_ms=open_timeout_ms, exit_on_failure=True)
    c = zenoh.Config.from_json5(json.dumps(config))
    return c


def _send(session: zenoh.Session, seq: int, source: str) -> None:
    from hoapstack.deploy.keys import Keys
    from hoapstack.deploy.messages import ComVelocityCommand, EStop

    k = Keys(ROBOT)
    command = ComVelocityCommand(ROBOT, seq, 0.0, 0.05, 0.001, 0, 0.0)
    session.put(k.cmd_com_velocity, command.encode())
    session.put(k.estop, EStop(ROBOT, seq, 0.0, source, "test").encode())


def _states(session: zenoh.Session, timeout: float = 5.0) -> bool:
    """Whether the robot's state reaches this session within ``timeout`` [s]."""
    got = threading.Event()
    sub = session.declare_subscriber(f"hoap/{ROBOT}/state", lambda s: got.set())
    try:
        return got.wait(timeout)
    finally:
        sub.undeclare()


@pytest.mark.timeout(60)
def test_policy_commands_and_everyone_reads_state(lab, robot):
    """(a) The policy identity's command and e-stop arrive; its token is seen; state is read."""
    out, _ = lab
    with zenoh.open(zenoh.Config.from_file(str(out / f"policy.{ROBOT}.policy" / "zenoh.json5"))
                    ) as s:
        token = s.liveliness().declare_token(f"hoap/{ROBOT}/alive/policy/policy")
        assert _states(s), "the policy node does not get the robot's state"
        _send(s, 1, "policy")
        assert robot.expect("cmd 1"), robot.seen
        assert robot.expect("estop policy"), robot.seen
        assert robot.expect(f"alive hoap/{ROBOT}/alive/policy/policy"), robot.seen
        token.undeclare()


@pytest.mark.timeout(60)
def test_operator_stops_but_cannot_command(lab, robot):
    """(c) An authenticated operator: its e-stop arrives, its command and fake token do not."""
    out, _ = lab
    with zenoh.open(zenoh.Config.from_file(
            str(out / f"operator.{ROBOT}.operator" / "zenoh.json5"))) as s:
        token = s.liveliness().declare_token(f"hoap/{ROBOT}/alive/policy/fake")
        assert _states(s), "the operator does not get the robot's state"
        _send(s, 2, "operator")
        # The e-stop went after the command on the same link: once it is in, a command
        # that had passed would be in too.
        assert robot.expect("estop operator"), robot.seen
        seen = robot.drain()
        assert "cmd 2" not in seen, "the operator commanded the robot"
        assert f"alive hoap/{ROBOT}/alive/policy/fake" not in seen
        token.undeclare()


@pytest.mark.timeout(60)
def test_unlisted_lab_certificate_may_read_only(lab, robot, tmp_path):
    """(c) A certificate from the lab CA with a CN the ACL does not name: no command, no stop."""
    from hoapstack.deploy.security.certs import load_ca, make_node

    out, _ = lab
    ca = load_ca(out / "ca" / "ca.pem", out / "ca" / "ca.key")
    rogue = make_node(ca, f"policy.{ROBOT}.rogue")
    (tmp_path / "r.pem").write_bytes(rogue.cert_pem())
    (tmp_path / "r.key").write_bytes(rogue.key_pem())
    files = {f"{side}_{kind}": str(tmp_path / f"r.{ext}") for side in ("listen", "connect")
             for kind, ext in (("certificate", "pem"), ("private_key", "key"))}
    with zenoh.open(peer_config(out / f"policy.{ROBOT}.policy" / "zenoh.json5", **files)) as s:
        assert _states(s), "an authenticated peer should read the state"
        _send(s, 3, "rogue")
        seen = robot.drain(1.0)
        assert "cmd 3" not in seen and "estop rogue" not in seen, seen


def _serve_and_fetch(node_dir: Path, name: str, robot: Child) -> tuple[str, int]:
    """A policy node of ``name`` in joint-trajectory mode on ``node_dir``'s identity serves
    the learned file's trajectory; the robot is asked to fetch it. (What the robot said,
    how many queries reached the server.)"""
    from hoapstack.deploy.bus import Bus
    from hoapstack.deploy.keys import Keys
    from hoapstack.deploy.messages import EStop
    from hoapstack.deploy.nodes.policy import PolicyNode
    from hoapstack.learning.export import load_learned

    with Bus(zenoh.Config.from_file(str(node_dir / "zenoh.json5")), ROBOT) as bus:
        node = PolicyNode(bus, load_learned(ROOT / "examples" / "learned.npz"),
                          mode="joint-trajectory", name=name)
        assert _states(bus.session), f"{name}: no state from the robot"
        # After the queryable's declaration on the same link: if it passed, the query finds it.
        bus.session.put(Keys(ROBOT).estop, EStop(ROBOT, 1, 0.0, f"fetch-{name}", "t").encode())
        prefix = f"trajectory fetch-{name} "
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            said = [ln for ln in robot.drain(0.2) if ln.startswith(prefix)]
            if said:
                return said[0][len(prefix):], node.served
        return "nothing", node.served


@pytest.mark.timeout(90)
def test_policy_serves_a_joint_trajectory_the_robot_accepts(lab, robot):
    """(a) --mode joint-trajectory over mTLS + ACL: the policy's reply reaches the robot."""
    out, _ = lab
    said, served = _serve_and_fetch(out / f"policy.{ROBOT}.policy", "policy", robot)
    assert said == "accepted 1900" and served == 1, (said, served, robot.seen[-5:])


@pytest.mark.timeout(90)
def test_operator_cannot_serve_a_joint_trajectory(lab, robot):
    """(c) A lab certificate that is not a policy CN: its trajectory never reaches the robot."""
    out, _ = lab
    said, served = _serve_and_fetch(out / f"operator.{ROBOT}.operator", "operator", robot)
    assert said == "none", (said, served, robot.seen[-5:])
    assert served == 0, "the robot's query reached the operator's queryable"


@pytest.mark.timeout(150)
def test_joint_trajectory_deploy_over_mtls_is_served_and_played(tmp_path, reap):
    """Both `hoapstack deploy` nodes with the configs `hoapstack certs` writes: played, stands."""
    from hoapstack.deploy.security.bundle import write_lab
    from hoapstack.deploy.security.config import Lab

    write_lab(tmp_path, Lab(ROBOT), robot_listen=[f"tls/127.0.0.1:{free_port()}"])
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p))
    argv = [sys.executable, "-m", "hoapstack.cli", "deploy", "--json", "--yes", "--robot-id",
            ROBOT, "--policy", str(ROOT / "examples" / "learned.npz"), "--mode",
            "joint-trajectory", "--no-record"]
    procs = [subprocess.Popen([*argv, "--role", role, "--zenoh-config",
                               str(tmp_path / folder / "zenoh.json5"), *extra], env=env,
                              cwd=tmp_path, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True)
             for role, folder, extra in (
                 ("robot", f"robot.{ROBOT}", ["--backend", "dart", "--clock", "lockstep"]),
                 ("policy", f"policy.{ROBOT}.policy", []))]
    try:
        out, err = procs[0].communicate(timeout=120)
        procs[1].send_signal(signal.SIGINT)
        _, policy_err = procs[1].communicate(timeout=20)
    finally:
        reap(procs)
    lines = [ln for ln in out.splitlines() if ln.startswith("{")]
    assert lines, err[-800:]
    result = json.loads(lines[-1])
    assert result["trajectory_refused"] is None and result["trajectory_ticks"] == 1900, err
    assert result["fell"] is False and result["ended_held"] is True and result["ticks"] == 2400
    assert result["ball_momentum"] > 0.05  # the fist hit the ball
    assert "served (10 chunks)" in policy_err


def _intruders(out: Path, tmp: Path) -> dict[str, dict[str, object]]:
    """TLS settings of peers that must not get in, by name."""
    from hoapstack.deploy.security.certs import make_ca, make_node

    other = make_ca("another CA")
    # Impersonation: the policy node's very CN, signed by a CA the robot does not trust.
    fake = make_node(other, f"policy.{ROBOT}.policy")
    for name, data in (("o.pem", other.cert_pem()), ("f.pem", fake.cert_pem()),
                       ("f.key", fake.key_pem())):
        (tmp / name).write_bytes(data)
    fake_files = {"listen_certificate": str(tmp / "f.pem"),
                  "connect_certificate": str(tmp / "f.pem"),
                  "listen_private_key": str(tmp / "f.key"),
                  "connect_private_key": str(tmp / "f.key")}
    no_cert = dict.fromkeys(fake_files)  # trusts the lab CA but has no certificate
    return {"no certificate": {**no_cert, "enable_mtls": False},
            "other CA, trusts the lab CA": fake_files,
            "other CA only": {**fake_files, "root_ca_certificate": str(tmp / "o.pem")}}


@pytest.mark.timeout(60)
def test_peer_without_a_lab_certificate_cannot_connect(lab, robot, tmp_path):
    """(b) No certificate, or one from another CA: the open fails, or it never links."""
    out, endpoint = lab
    policy_file = out / f"policy.{ROBOT}.policy" / "zenoh.json5"
    for seq, (name, tls) in enumerate(_intruders(out, tmp_path).items(), start=10):
        with pytest.raises(zenoh.ZError, match="Unable to connect"):
            zenoh.open(peer_config(policy_file, open_timeout_ms=1000, **copy.deepcopy(tls)))
        # The default (peer mode retries in the background): it opens, but never links.
        with zenoh.open(peer_config(policy_file, **tls)) as s:
            _send(s, seq, name)
            time.sleep(0.5)
            _send(s, seq, name)
            assert not list(s.info.peers_zid()), f"{name}: linked to the robot"
        seen = robot.drain(0.2)
        assert f"cmd {seq}" not in seen and f"estop {name}" not in seen, (name, seen)
    # Plain TCP to the TLS port: no link either.
    c = peer_config(policy_file, open_timeout_ms=1000)
    c.insert_json5("transport/link/protocols", '["tcp"]')
    c.insert_json5("connect/endpoints", json.dumps([endpoint.replace("tls/", "tcp/")]))
    with pytest.raises(zenoh.ZError, match="Unable to connect"):
        zenoh.open(c)
    # The robot still takes the real policy node's command after all that.
    with zenoh.open(zenoh.Config.from_file(str(policy_file))) as s:
        assert _states(s)
        _send(s, 99, "policy-after")
        assert robot.expect("cmd 99"), robot.seen


# ---- the certificates and configs themselves ------------------------------------------

def test_written_lab_is_a_chain_with_private_keys(tmp_path):
    from cryptography import x509
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    from hoapstack.deploy.security.bundle import write_lab
    from hoapstack.deploy.security.config import Lab

    w = write_lab(tmp_path, Lab("hoap2", ("ppo", "cma"), ("desk",)),
                  robot_listen=["tls/192.168.1.10:7447"], robot_hosts=["hoap2.lab"])
    ca = x509.load_pem_x509_certificate((w.ca_dir / "ca.pem").read_bytes())
    assert set(w.nodes) == {"robot.hoap2", "policy.hoap2.ppo", "policy.hoap2.cma",
                            "operator.hoap2.desk"}
    for cn, (_, folder) in w.nodes.items():
        cert = x509.load_pem_x509_certificate((folder / "node.pem").read_bytes())
        cert.verify_directly_issued_by(ca)  # raises if not
        assert cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == cn
        eku = cert.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
        assert {ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH} <= set(eku)
        life = cert.not_valid_after_utc - cert.not_valid_before_utc
        assert dt.timedelta(days=300) < life < dt.timedelta(days=400)
        assert stat.S_IMODE((folder / "node.key").stat().st_mode) == 0o600
        assert (folder / "ca.pem").read_bytes() == (w.ca_dir / "ca.pem").read_bytes()
        zenoh.Config.from_file(str(folder / "zenoh.json5"))  # Zenoh takes it
    assert stat.S_IMODE((w.ca_dir / "ca.key").stat().st_mode) == 0o600
    robot = x509.load_pem_x509_certificate((tmp_path / "robot.hoap2" / "node.pem").read_bytes())
    san = robot.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert {"localhost", "hoap2.lab"} <= set(san.get_values_for_type(x509.DNSName))
    assert {"127.0.0.1", "192.168.1.10"} <= {str(a) for a in san.get_values_for_type(
        x509.IPAddress)}
    policy = json.loads((tmp_path / "policy.hoap2.ppo" / "zenoh.json5").read_text())
    assert policy["connect"]["endpoints"] == ["tls/192.168.1.10:7447"]
    assert policy["listen"]["endpoints"] == []


def test_acl_names_only_policy_cns_for_commands():
    from hoapstack.deploy.security.config import Lab, robot_acl

    acl = robot_acl(Lab("hoap2", ("ppo",), ("desk",)))
    assert acl["enabled"] and acl["default_permission"] == "deny"
    rules = {r["id"]: r for r in acl["rules"]}
    subjects = {s["id"]: s for s in acl["subjects"]}
    granted = [set(p["subjects"]) for p in acl["policies"] if "command" in p["rules"]]
    assert granted == [{"policy"}]
    assert subjects["policy"]["cert_common_names"] == ["policy.hoap2.ppo"]
    assert rules["command"]["key_exprs"] == ["hoap/hoap2/cmd/**"]
    assert rules["command"]["flows"] == ["ingress"]


def test_refuses_to_overwrite_without_force(tmp_path, capsys):
    from hoapstack.commands.deployment import certs
    from hoapstack.deploy.security.certs import CertificateError

    parser = argparse.ArgumentParser()
    certs.register(parser.add_subparsers())
    run = lambda *a: certs.run(parser.parse_args(["certs", "--out", str(tmp_path), *a]))  # noqa: E731
    assert run("--robot-id", "hoap2") == 0
    key = tmp_path / "robot.hoap2" / "node.key"
    before, ca_before = key.read_bytes(), (tmp_path / "ca" / "ca.pem").read_bytes()
    with pytest.raises(CertificateError, match="exists; pass --force"):
        run("--robot-id", "hoap2")
    assert key.read_bytes() == before
    assert run("--robot-id", "hoap2", "--policy-node", "ppo", "--force") == 0
    assert key.read_bytes() != before  # re-issued ...
    assert (tmp_path / "ca" / "ca.pem").read_bytes() == ca_before  # ... by the same CA
    assert (tmp_path / "policy.hoap2.ppo" / "node.pem").exists()
    assert "reused" in capsys.readouterr().out


def test_bad_input_is_one_line_errors(tmp_path):
    from hoapstack.deploy.errors import InvalidEndpoint, InvalidName, InvalidRobotId
    from hoapstack.deploy.security.config import Lab, secure_config

    with pytest.raises(InvalidRobotId):
        Lab("Bad/Id")
    with pytest.raises(InvalidName, match="must match"):
        Lab("hoap2", ("a/b",))
    with pytest.raises(InvalidName, match="repeat"):
        Lab("hoap2", ("x",), ("y", "y"))
    with pytest.raises(InvalidName, match="over 64"):
        Lab("hoap2", ("p" * 64,))
    with pytest.raises(InvalidEndpoint, match="tls/ only"):
        secure_config("robot", tmp_path, lab=Lab("hoap2"), listen=["tcp/127.0.0.1:7447"])


if __name__ == "__main__":
    if sys.argv[1:2] == ["robot"]:
        sys.exit(robot_main(sys.argv[2], float(sys.argv[3])))
    sys.exit(f"usage: {sys.argv[0]} robot CONFIG LIFETIME")
