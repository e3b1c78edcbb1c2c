"""A second Zenoh node for the cross-process tests, and ``measure()`` of the bus figures.

Run as ``python zenoh_child.py MODE --connect ENDPOINT [...]`` (the tests do this):

- ``publish``: publish ``--count`` commands for robot ``test``, then a garbage payload and
  another robot's command, then exit;
- ``token``: declare the policy token ``hoap/test/alive/policy/child`` and wait (to be killed);
- ``echo``: send back every command payload it receives, unchanged, on ``hoap/test/echo``;
- ``stream``: publish ``--count`` commands at 20 Hz, as a policy node does, then exit.

``python zenoh_child.py measure`` prints the command round-trip latency across two
processes (p50/p99) and how long a SIGKILLed peer's token takes to disappear.
Every wait is bounded: a child never outlives ``--lifetime`` seconds.
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from hoapstack.deploy.bus import Bus, make_config
from hoapstack.deploy.messages import ComVelocityCommand

ROBOT = "test"
ECHO_KEY = f"hoap/{ROBOT}/echo"
ROOT = Path(__file__).resolve().parents[2]


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def spawn(mode: str, endpoint: str, *args: str, lifetime: float = 30.0) -> subprocess.Popen:
    """Start this script as a child process connecting to ``endpoint``."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p))
    return subprocess.Popen([sys.executable, __file__, mode, "--connect", endpoint,
                             "--lifetime", str(lifetime), *args],
                            env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, text=True)


def stop(proc: subprocess.Popen) -> None:
    """Kill ``proc`` if it still runs, and reap it (bounded)."""
    if proc.poll() is None:
        proc.kill()
    try:
        proc.wait(timeout=10)
    finally:
        if proc.stdout:
            proc.stdout.close()


def _wait_until(cond, timeout: float, step: float = 0.005) -> bool:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            return False
        time.sleep(step)
    return True


def _child(args: argparse.Namespace) -> int:
    signal.alarm(int(args.lifetime) + 1)  # never outlive the test, whatever happens
    config = make_config(listen=[], connect=[args.connect], lease=args.lease)
    with Bus(config, ROBOT) as bus:
        if args.mode in ("publish", "stream"):
            pub = bus.publisher(bus.keys.cmd_com_velocity, ComVelocityCommand)
            if not _wait_until(lambda: pub.matching_status, args.lifetime):
                return 2
            if args.mode == "stream":
                return _stream(pub, args.count)
            for i in range(args.count):
                pub.put(ComVelocityCommand(ROBOT, i, time.time(), 0.001 * (i % 200) - 0.1,
                                           1e-4, i, 0.0).encode())
            pub.put(b"\x00\x01\x00\x00garbage")
            pub.put(ComVelocityCommand("other", args.count, time.time(), 0.0, 0.0, 0, 0.0).encode())
            time.sleep(0.5)  # let the last samples leave before the session closes
        elif args.mode == "token":
            token = bus.token(bus.keys.alive_policy("child"))  # kept: dropping undeclares it
            print("ready", flush=True)
            time.sleep(args.lifetime)
            token.undeclare()
        elif args.mode == "echo":
            echo = bus.session.declare_publisher(ECHO_KEY)
            sub = bus.session.declare_subscriber(
                bus.keys.cmd_com_velocity, lambda s: echo.put(s.payload.to_bytes()))
            print("ready", flush=True)
            time.sleep(args.lifetime)
            sub.undeclare()
    return 0


def _stream(pub, count: int) -> int:
    for i in range(count):
        pub.put(ComVelocityCommand(ROBOT, i + 1, time.time(), 0.0, 0.0, i, 0.0).encode())
        time.sleep(0.05)
    time.sleep(0.5)  # let the last samples leave before the session closes
    return 0


def measure(samples: int = 300, lease: float | None = 1.0) -> dict[str, float | int]:
    """Round-trip latency of a command through an echo child [ms], token loss after SIGKILL.

    Args:
        samples: round trips timed (after 20 for warm-up).
        lease: the observer's transport lease [s]; None for Zenoh's default (10 s).

    Returns:
        ``rtt_p50_ms``, ``rtt_p99_ms``, ``rtt_max_ms`` and ``token_lost_ms``.
    """
    import threading

    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    with Bus(make_config(listen=[endpoint], lease=lease), ROBOT) as bus:
        alive = bus.watch(bus.keys.alive_any)
        got = threading.Event()
        bus.session.declare_subscriber(ECHO_KEY, lambda s: got.set())
        pub = bus.publisher(bus.keys.cmd_com_velocity, ComVelocityCommand)
        echo = spawn("echo", endpoint, lifetime=60)
        try:
            assert echo.stdout and echo.stdout.readline().strip() == "ready"
            assert _wait_until(lambda: pub.matching_status, 10)
            rtt = []
            for i in range(samples + 20):
                got.clear()
                t0 = time.perf_counter()
                pub.put(ComVelocityCommand(ROBOT, i, time.time(), 0.0, 0.0, i, 0.0).encode())
                if got.wait(2.0) and i >= 20:  # the first ones warm up the routes
                    rtt.append((time.perf_counter() - t0) * 1e3)
        finally:
            stop(echo)
        child = spawn("token", endpoint, lifetime=60)
        try:
            assert child.stdout and child.stdout.readline().strip() == "ready"
            key = bus.keys.alive_policy("child")
            assert alive.wait(lambda a: key in a, 10)
            t0 = time.perf_counter()
            child.send_signal(signal.SIGKILL)
            lost = alive.wait(lambda a: key not in a, 10)
            token_ms = (time.perf_counter() - t0) * 1e3 if lost else float("inf")
        finally:
            stop(child)
    rtt.sort()
    return {"rtt_p50_ms": rtt[len(rtt) // 2], "rtt_p99_ms": rtt[int(len(rtt) * 0.99)],
            "rtt_max_ms": rtt[-1], "samples": len(rtt), "token_lost_ms": token_ms}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("mode", choices=["publish", "stream", "token", "echo", "measure"])
    p.add_argument("--connect", default="")
    p.add_argument("--count", type=int, default=100)
    p.add_argument("--lease", type=float, default=1.0, help="[s]; 0: Zenoh's default")
    p.add_argument("--lifetime", type=float, default=30.0, help="[s] exit after this at most")
    args = p.parse_args()
    if args.mode == "measure":
        for name, value in measure(lease=args.lease or None).items():
            print(f"{name}: {value:.3f}" if isinstance(value, float) else f"{name}: {value}")
        return 0
    return _child(args)


if __name__ == "__main__":
    sys.exit(main())
