"""Network faults between the policy node and the robot node, during a realtime DART deploy.

The policy node connects to a small TCP proxy on loopback (:class:`FaultProxy`) that
forwards to the robot node's listen port and, on command, delays every byte, stalls the
stream (what lost packets look like to a TCP reader: nothing, then everything) and cuts the
connection (both sockets closed, new connections refused until it heals). The robot must
keep its balance throughout (stale -> hold the CoM), count the stale events, and take the
policy's commands again once the cut heals and Zenoh has reconnected.
"""

from __future__ import annotations

import json
import queue
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from hoapstack.deploy.bus import Bus, make_config
from hoapstack.deploy.messages import RobotState
from hoapstack.deploy.nodes.launch import free_port

ROOT = Path(__file__).resolve().parents[2]
LEARNED = ROOT / "examples" / "learned.npz"

pytestmark = [pytest.mark.timeout(120), pytest.mark.skipif(not LEARNED.is_file(),
                                                           reason="no examples/learned.npz")]


class FaultProxy:
    """A TCP forwarder 127.0.0.1:``port`` -> 127.0.0.1:``upstream`` with injected faults.

    Each direction of each connection has a reader thread (stamps chunks as they arrive)
    and a writer thread (sends each one ``delay`` seconds after its arrival, in order, and
    none while stalled). Everything is daemonic and :meth:`close` ends it all.
    """

    def __init__(self, upstream: int):
        self.upstream = upstream
        self.delay = 0.0
        self.stalled = threading.Event()
        self.refusing = threading.Event()
        self.connections = 0
        self._socks: list[socket.socket] = []
        self._lock = threading.Lock()
        self._closed = threading.Event()
        self._server = socket.create_server(("127.0.0.1", 0))
        self._server.settimeout(0.05)
        self.port = int(self._server.getsockname()[1])
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self) -> None:
        while not self._closed.is_set():
            try:
                down, _ = self._server.accept()
            except (TimeoutError, OSError):
                continue
            if self.refusing.is_set():
                down.close()
                continue
            try:
                up = socket.create_connection(("127.0.0.1", self.upstream), timeout=1.0)
            except OSError:
                down.close()
                continue
            with self._lock:
                self.connections += 1
                self._socks += [down, up]
            for src, dst in ((down, up), (up, down)):
                q: queue.Queue = queue.Queue()
                threading.Thread(target=self._read, args=(src, q), daemon=True).start()
                threading.Thread(target=self._write, args=(dst, q), daemon=True).start()

    def _read(self, src: socket.socket, q: queue.Queue) -> None:
        src.settimeout(0.05)
        while not self._closed.is_set():
            try:
                data = src.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                break
            if not data:
                break
            q.put((time.monotonic(), data))
        q.put(None)

    def _write(self, dst: socket.socket, q: queue.Queue) -> None:
        while not self._closed.is_set():
            item = q.get()
            if item is None:
                break
            arrived, data = item
            while (self.stalled.is_set() or time.monotonic() < arrived + self.delay) \
                    and not self._closed.is_set():
                time.sleep(0.001)
            try:
                dst.sendall(data)
            except OSError:
                break
        self._shut(dst)

    @staticmethod
    def _shut(s: socket.socket) -> None:
        try:
            s.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        s.close()

    def cut(self) -> None:
        """Close every forwarded connection and refuse new ones until :meth:`heal`."""
        self.refusing.set()
        with self._lock:
            socks, self._socks = self._socks, []
        for s in socks:
            self._shut(s)

    def heal(self) -> None:
        self.refusing.clear()

    def close(self) -> None:
        self._closed.set()
        self.cut()
        self._server.close()


# The policy node's Zenoh retries its connect endpoint every 100-200 ms (default 1-4 s):
# the whole decision window is 1.4 s of robot clock, and the resumed commands must land in it.
ZENOH = """{mode: "peer", scouting: {multicast: {enabled: false}},
 connect: {retry: {period_init_ms: 100, period_max_ms: 200, period_increase_factor: 1.5}}}"""


@pytest.fixture
def proxy_and_nodes(tmp_path, reap):
    """(proxy, robot process, policy process, robot endpoint); all stopped at teardown."""
    (tmp_path / "policy.json5").write_text(ZENOH)
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    proxy = FaultProxy(port)
    base = [sys.executable, "-m", "hoapstack.cli", "deploy", "--json", "--policy", str(LEARNED),
            "--backend", "dart"]
    kw = {"stdin": subprocess.DEVNULL, "stdout": subprocess.PIPE, "stderr": subprocess.PIPE,
          "text": True}
    procs: list[subprocess.Popen] = []
    try:
        procs.append(subprocess.Popen([*base, "--role", "robot", "--listen", ep], **kw))
        procs.append(subprocess.Popen([*base, "--role", "policy", "--no-listen", "--connect",
                                       f"tcp/127.0.0.1:{proxy.port}", "--zenoh-config",
                                       str(tmp_path / "policy.json5")], **kw))
        yield proxy, procs[0], procs[1], ep
    finally:
        reap(procs)
        proxy.close()


def test_delay_stall_and_cut_hold_the_robot_up_and_control_resumes(proxy_and_nodes):
    proxy, robot, policy, ep = proxy_and_nodes
    ticks: list[int] = []
    log: list[tuple[str, int]] = []

    def at(what: str) -> None:
        log.append((what, ticks[-1] if ticks else -1))

    def robot_ms(n: int) -> None:
        """Wait for ``n`` ticks of robot clock (bounded): faults sized in the robot's time."""
        start, deadline = ticks[-1], time.monotonic() + 10
        while ticks[-1] < start + n and time.monotonic() < deadline:
            time.sleep(0.002)

    observer = make_config(listen=[], connect=[ep])  # straight to the robot, not proxied
    # The robot process may not listen yet: retry often, not after Zenoh's 1-4 s back-off.
    observer.insert_json5("connect/retry", "{period_init_ms: 50, period_max_ms: 100}")
    with Bus(observer, "hoap2") as bus:
        sub = bus.subscribe(bus.keys.state, RobotState, lambda s: ticks.append(s.tick))
        deadline = time.monotonic() + 60
        while not (ticks and ticks[-1] >= 560) and time.monotonic() < deadline:
            time.sleep(0.002)
        assert ticks and ticks[-1] >= 560, "the robot never reached its decisions"
        assert ticks[-1] < 700, f"seen from tick {ticks[0]} only: the faults would come late"
        assert proxy.connections >= 1
        at("delay 30 ms")
        proxy.delay = 0.03        # late but regular: commands still fresh
        robot_ms(100)
        at("stall")
        proxy.stalled.set()       # nothing for 180 ms of robot clock, then all at once
        robot_ms(180)
        proxy.stalled.clear()
        proxy.delay = 0.0
        robot_ms(60)
        at("cut")
        proxy.cut()
        robot_ms(150)
        at("heal")
        proxy.heal()
        out_text, err = robot.communicate(timeout=90)
        del sub
    lines = [ln for ln in out_text.splitlines() if ln.startswith("{")]
    assert lines, err[-800:]
    out = json.loads(lines[-1])
    why = (out, log, err[-1500:])
    assert out["fell"] is False and out["ended_held"] is True, why
    assert out["stale_events"] >= 2, why  # the stall and the cut each made the robot hold
    assert proxy.connections >= 2, why    # the policy's session came back through the proxy
    # control resumed after the cut healed: the robot's phases go back from the last stale
    # hold to tracking the policy
    phases = [p["phase"] for p in out["phases"]]
    last_stale = max((i for i, name in enumerate(phases) if name == "stale"), default=None)
    assert last_stale is not None and "resume" in phases[last_stale:], why
    assert out["commands_received"] >= 10, why
    assert out["latency_us_p99"] > 20e3, why  # the 30 ms delay shows in the command stamps
