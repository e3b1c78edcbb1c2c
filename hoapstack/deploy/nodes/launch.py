"""Running the nodes: one in this process, or both as separate processes on this host.

:func:`run_robot` and :func:`run_policy` open the node's bus and run it here;
:func:`run_both` starts each as its own ``hoapstack deploy --role ...`` process, the robot
listening on a free loopback port and the policy connecting to it, and merges their JSON
summaries. Every wait is bounded and both children are stopped whatever happens.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from hoapstack.deploy.bus import Bus
from hoapstack.deploy.errors import DeployError
from hoapstack.deploy.nodes.noball import run_no_ball
from hoapstack.deploy.nodes.policy import PolicyNode
from hoapstack.deploy.nodes.punch import run_punch
from hoapstack.deploy.nodes.robot import RobotNode, RobotNodeConfig, stop_on_signals
from hoapstack.deploy.zenoh_config import check_exposure, effective_config, make_config
from hoapstack.learning.export import load_learned

POLICY_NICE = 5
"""How much :func:`run_both` lowers the policy node's CPU priority (``os.nice``): on one
host the two nodes share the cores, and the robot node's 1 kHz loop should win a core over
the policy's 20 Hz decisions."""
DEFAULT_LEASE = 0.8
"""Transport lease of the deploy nodes [s]: a silent (frozen, unplugged) peer's tokens go
within about this long; a killed one's at once (its socket closes)."""


@dataclass(frozen=True)
class BusOptions:
    """Where a node's Zenoh session listens and connects (see :mod:`hoapstack.deploy.bus`);
    ``insecure`` allows plain endpoints beyond loopback, ``scouting`` turns scouting on."""

    listen: tuple[str, ...] | None = None
    connect: tuple[str, ...] = ()
    zenoh_config: Path | None = None
    lease: float = DEFAULT_LEASE
    insecure: bool = False
    scouting: bool = False

    def check(self) -> None:
        """Raise what :meth:`open` would about the config (``InsecureBus``...), warning of
        nothing: for a launcher that starts the nodes elsewhere."""
        check_exposure(effective_config(listen=self.listen, connect=self.connect,
                                        config_file=self.zenoh_config, lease=self.lease,
                                        scouting=self.scouting), self.insecure)

    def open(self, robot_id: str) -> Bus:
        return Bus(make_config(listen=self.listen, connect=self.connect,
                               config_file=self.zenoh_config, lease=self.lease,
                               scouting=self.scouting, insecure=self.insecure), robot_id)


@dataclass(frozen=True)
class DeployPlan:
    """One deployment: which file, robot, backend, clock and mode.

    Attributes:
        policy: the learned.npz.
        robot_id: the robot's id (scopes every key).
        robot: the robot node's options; mode: the policy node's mode.
        bus: the robot node's bus (``run_both`` connects the policy to it).
        duration: robot-clock run length [s] (None: the task's end + the hold after).
        nice: lower this node's CPU priority by this much before it runs (``os.nice``).
    """

    policy: Path
    robot_id: str = "hoap2"
    robot: RobotNodeConfig = field(default_factory=RobotNodeConfig)
    mode: str = "feedback"
    bus: BusOptions = field(default_factory=BusOptions)
    nice: int = 0


def _lower_priority(nice: int) -> None:
    if nice > 0:
        os.nice(nice)


def run_robot(plan: DeployPlan) -> dict[str, Any]:
    """Run the robot node in this process; its summary."""
    learned = load_learned(plan.policy)  # refuses another robot description's file
    _lower_priority(plan.nice)
    with plan.bus.open(plan.robot_id) as bus:
        # the file read here is the one hashed into the recording (policy_sha256)
        node = RobotNode(bus, learned.task, replace(plan.robot, policy=str(plan.policy)))
        try:
            return run_task(node)
        finally:
            node.wire.close()


def run_task(node: RobotNode) -> dict[str, Any]:
    """Run the node's task, then stop; return the summary (``fell``, ``ticks``,
    ``overruns``, ``commands_received``, ``commands_rejected``, ``stale_events``,
    ``ball_momentum``, ``handover_max_force_step_n``, ``latency_us_p50``/``p99``, ...):
    the ball punch where the backend holds a ball, else the no-ball task. The node's
    e-stop guard runs for the whole task (:mod:`hoapstack.deploy.estop_guard`)."""
    node.guard.start()
    try:
        with stop_on_signals(node.inbox):
            punch = node.config.resolved_task() == "punch"
            if punch and node.config.has_ball():
                return run_punch(node)
            return run_no_ball(node, punch=punch)
    finally:
        node.guard.close()


def run_policy(plan: DeployPlan, duration: float | None = None) -> dict[str, Any]:
    """Run the policy node in this process until SIGINT/SIGTERM or ``duration`` [s, wall]."""
    learned = load_learned(plan.policy)
    _lower_priority(plan.nice)
    stop = threading.Event()
    old = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        with plan.bus.open(plan.robot_id) as bus:
            return PolicyNode(bus, learned, plan.mode).run(duration, stop)
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def node_argv(plan: DeployPlan, role: str) -> list[str]:
    """The ``hoapstack deploy`` command line of one node of ``plan``."""
    r, b = plan.robot, plan.bus
    options = dict(r.backend_options)
    port = options.pop("port", None)  # the serial config refuses a command line without it
    argv = [sys.executable, "-m", "hoapstack.cli", "deploy", "--role", role, "--json", "--yes",
            "--policy", str(plan.policy), "--robot-id", plan.robot_id, "--mode", plan.mode,
            "--backend", r.backend, "--clock", r.clock, "--lease", repr(b.lease),
            "--task", r.task, "--ramp", repr(r.ramp),
            "--backend-options-json", json.dumps(options)]
    if port is not None:
        argv += ["--port", str(port)]
    if r.duration is not None:
        argv += ["--duration", repr(r.duration)]
    if plan.nice:
        argv += ["--nice", str(plan.nice)]
    if role == "robot":  # the robot node records; the policy node does not
        argv += ["--record", r.record] if r.record is not None else ["--no-record"]
    for e in b.listen if b.listen is not None else ():
        argv += ["--listen", e]
    if b.listen is not None and not b.listen:
        argv += ["--no-listen"]
    for e in b.connect:
        argv += ["--connect", e]
    if b.zenoh_config is not None:
        argv += ["--zenoh-config", str(b.zenoh_config)]
    if b.insecure:
        argv += ["--insecure"]
    if b.scouting:
        argv += ["--scouting"]
    return argv


def local_endpoint(endpoint: str) -> str:
    """The endpoint a process on this host connects to for a listener on ``endpoint``:
    the loopback address for every-interface hosts (``0.0.0.0``, ``[::]``)."""
    proto, _, address = endpoint.partition("/")
    host, sep, rest = address.rpartition(":")
    loopback = {"0.0.0.0": "127.0.0.1", "[::]": "[::1]"}.get(host)
    return f"{proto}/{loopback}{sep}{rest}" if loopback else endpoint


def _summary(proc: subprocess.Popen, who: str) -> dict[str, Any]:
    out = proc.stdout.read() if proc.stdout else ""
    lines = [ln for ln in out.splitlines() if ln.startswith("{")]
    if not lines:
        raise DeployError(f"the {who} node exited with code {proc.returncode} and no summary "
                          "(its error is on stderr above)")
    return dict(json.loads(lines[-1]))


def _stop(proc: subprocess.Popen, sig: int = signal.SIGTERM, timeout: float = 10.0) -> None:
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


def run_both(plan: DeployPlan, timeout: float = 600.0) -> dict[str, Any]:
    """Start the robot and the policy node as two processes over loopback; merged summary.

    The robot node listens on ``plan.bus.listen`` (default: a free loopback port), the
    policy node connects to its first endpoint and runs :data:`POLICY_NICE` lower in CPU
    priority. Returns the robot's summary with the
    policy's under ``"policy"``.
    """
    listen = plan.bus.listen or (f"tcp/127.0.0.1:{free_port()}",)
    robot_plan = replace(plan, bus=replace(plan.bus, listen=listen))
    # over loopback where the robot listens on every interface: the policy is exposed only
    # when the robot's own endpoint is (and then needs --insecure, as the robot does)
    policy_plan = replace(plan, bus=BusOptions(listen=(), connect=(local_endpoint(listen[0]),),
                                               lease=plan.bus.lease,
                                               insecure=plan.bus.insecure),
                          nice=max(plan.nice, POLICY_NICE))
    env = dict(os.environ)
    kw: dict[str, Any] = {"stdin": subprocess.DEVNULL, "stdout": subprocess.PIPE, "text": True,
                          "env": env}
    robot = subprocess.Popen(node_argv(robot_plan, "robot"), **kw)
    policy = None
    try:
        policy = subprocess.Popen(node_argv(policy_plan, "policy"), **kw)
        try:
            robot.wait(timeout)
        except KeyboardInterrupt:  # Ctrl-C reached the children too: let the robot stop
            _stop(robot, signal.SIGINT)
        result = _summary(robot, "robot")
        _stop(policy)
        result["policy"] = _summary(policy, "policy")
        return result
    finally:
        for proc in (robot, policy):
            if proc is not None:
                _stop(proc, signal.SIGKILL if proc is robot else signal.SIGTERM)
                if proc.stdout:
                    proc.stdout.close()
