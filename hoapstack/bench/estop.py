"""How fast an e-stop holds the robot (``hoapstack bench estop``).

Example::

    from hoapstack.bench.estop import measure, format_report
    print(format_report(measure(stops=20)))

Each part sends ``stops`` e-stops over Zenoh on loopback (a second session of this
process, as ``hoapstack estop`` does: :func:`~hoapstack.deploy.nodes.tools.send_estop`, a
fresh session each time) to a loop that drives a backend at 1 kHz and checks its inbox
between two ticks, as the robot node does, with the robot node's
:class:`~hoapstack.deploy.estop_guard.EStopGuard` beside it. After each stop the
backend is re-armed (deactivated, the device's stop released, activated) and a new guard
and inbox are made. The parts:

- ``loop``: the mock backend paced at 1 kHz by the loop: receipt -> first held target in
  robot ticks (p50/p99; goal 1) and the ``estop`` round trip, put -> acknowledgement
  (goal <= 100 ms);
- ``stalled``: the same with the loop stalled (it runs no tick while the stop arrives): the
  guard holds and acknowledges;
- ``device``: the serial backend against ``hoapstack emulate --plant kinematic`` on a pty
  (its own 1 kHz pacing): receipt -> the device's receipt of the ESTOP frame [ms, wall]
  (the emulator stamps each frame with the host's monotonic clock; goal <= 5 ms), ticks
  and the round trip as above.

Figures, never assertions: the tests check the outcomes in robot ticks.
"""

from __future__ import annotations

import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hoapstack.bench import Progress
from hoapstack.constants import TICK
from hoapstack.deploy.bus import Bus, make_config
from hoapstack.deploy.estop_guard import EStopGuard
from hoapstack.deploy.messages import EStop
from hoapstack.deploy.nodes.inbox import Inbox
from hoapstack.deploy.nodes.launch import free_port
from hoapstack.deploy.nodes.tools import send_estop
from hoapstack.hal.backend import Backend
from hoapstack.hal.lifecycle import State

ROBOT = "bench"


@dataclass
class Part:
    """The samples of one part (ticks, round trips [ms], device latencies [ms])."""

    name: str
    ticks: list[int] = field(default_factory=list)
    round_trip_ms: list[float] = field(default_factory=list)
    device_ms: list[float] = field(default_factory=list)
    held_by: dict[str, int] = field(default_factory=dict)
    unacked: int = 0

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"stops": len(self.round_trip_ms) + self.unacked,
                               "unacknowledged": self.unacked, "held_by": self.held_by}
        for key, values in (("ticks", self.ticks), ("round_trip_ms", self.round_trip_ms),
                            ("device_ms", self.device_ms)):
            if values:
                a = np.asarray(values, dtype=float)
                out[f"{key}_p50"] = float(np.percentile(a, 50))
                out[f"{key}_p99"] = float(np.percentile(a, 99))
                out[f"{key}_max"] = float(a.max())
        return out


class _Loop:
    """A 1 kHz loop on ``backend``: stop check between two ticks, read, hold, step.

    ``pace``: the loop keeps the 1 ms grid itself (a backend that does not pace). While
    ``stalled`` is set it runs no tick (a hung loop); while ``paused`` the bench re-arms.
    """

    def __init__(self, backend: Backend, pace: bool):
        self.backend, self.pace = backend, pace
        self.guard: EStopGuard | None = None
        self.inbox: Inbox | None = None
        self.stalled = threading.Event()
        self.paused = threading.Event()
        self.idle = threading.Event()
        self.quit = False
        self._thread = threading.Thread(target=self._run, name="bench-loop", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self.quit = True
        self._thread.join(timeout=5.0)

    def _run(self) -> None:
        b, nxt = self.backend, time.monotonic()
        while not self.quit:
            if self.paused.is_set() or self.stalled.is_set():
                self.idle.set()
                time.sleep(0.0005)
                nxt = time.monotonic()
                continue
            self.idle.clear()
            inbox, guard = self.inbox, self.guard
            if inbox is not None and guard is not None and inbox.stop_reason() == "estop":
                guard.hold(b)  # the loop acts on the stop between two ticks
            b.read()
            if b.state is State.ACTIVE:
                b.write(b.hold_command())
            b.step()
            if self.pace:  # as DART's real-time pacer: sleep to the next 1 ms deadline
                nxt += TICK
                time.sleep(max(0.0, nxt - time.monotonic()))


def _arm(bus: Bus, loop: _Loop) -> tuple[EStopGuard, Any]:
    """A fresh guard and inbox (with its subscriber) for the next stop."""
    guard, inbox = EStopGuard(bus), Inbox()
    guard.attach(loop.backend)
    sub = bus.subscribe(bus.keys.estop, EStop, inbox.on_estop)
    guard.start()
    loop.guard, loop.inbox = guard, inbox
    return guard, sub


def _rearm(loop: _Loop, serial: bool) -> None:
    """Deactivate, release the device's stop, activate again (the loop paused)."""
    loop.paused.set()
    loop.idle.wait(1.0)
    b = loop.backend
    if b.state is State.ACTIVE:
        b.deactivate()
    if serial:
        b.release_estop()  # type: ignore[attr-defined]
    b.activate()
    loop.paused.clear()


def _run_part(part: Part, backend: Backend, *, stops: int, stalled: bool, pace: bool,
              serial: bool, progress: Progress | None) -> list[float]:
    """Send ``stops`` stops to a loop on ``backend``; the guard's receipt times [monotonic]."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    receipts: list[float] = []
    with Bus(make_config(listen=[endpoint]), ROBOT) as bus:
        loop = _Loop(backend, pace)
        loop.start()
        try:
            for _ in range(stops):
                guard, sub = _arm(bus, loop)
                time.sleep(0.05)  # a few ticks before the stop
                if stalled:
                    loop.stalled.set()
                    loop.idle.wait(1.0)
                r = send_estop(make_config(listen=[], connect=[endpoint]), ROBOT, "bench",
                               "bench estop", wait=3.0, timeout=2.0)
                loop.stalled.clear()
                figures = guard.summary()
                guard.close()
                sub.undeclare()
                if r.ack is None or r.round_trip is None:
                    part.unacked += 1
                else:
                    part.round_trip_ms.append(r.round_trip * 1e3)
                    if figures["estop_ticks"] is not None:
                        part.ticks.append(int(figures["estop_ticks"]))
                    by = str(figures["estop_held_by"])
                    part.held_by[by] = part.held_by.get(by, 0) + 1
                if guard.received_at is not None:
                    receipts.append(guard.received_at)
                _rearm(loop, serial)
                if progress is not None:
                    progress.update(1)
        finally:
            loop.stop()
    return receipts


def measure(stops: int = 20, progress: Progress | None = None) -> dict[str, Any]:
    """Run the three parts (module docstring); their figures."""
    from hoapstack.hal.mock import MockBackend

    out: dict[str, Any] = {}
    for name, stalled in (("loop", False), ("stalled", True)):
        part = Part(name)
        with MockBackend() as b:
            b.activate()
            _run_part(part, b, stops=stops, stalled=stalled, pace=True, serial=False,
                      progress=progress)
        out[name] = part.as_dict()
    out["device"] = _device(stops, progress)
    return out


def _device(stops: int, progress: Progress | None) -> dict[str, Any]:
    """The serial part against the emulator (kinematic plant)."""
    import json

    from hoapstack.hal.emulator.process import EmulatorProcess
    from hoapstack.hal.serial.backend import SerialBackend

    part = Part("device")
    with tempfile.TemporaryDirectory(prefix="hoap2-estop-") as tmp:
        with EmulatorProcess(Path(tmp) / "hoap2", plant="kinematic") as emu:
            b = SerialBackend(port=str(emu.link), deadline=0.5, device_deadline=5.0,
                              realtime=True)
            with b:
                b.activate()
                receipts = _run_part(part, b, stops=stops, stalled=False, pace=False,
                                     serial=True, progress=progress)
            emu.stop()
        frames = json.loads(emu.stdout.strip().splitlines()[-1])["estop_times"]
    part.device_ms = [(f - r) * 1e3 for f, r in zip(frames, receipts, strict=False)]
    return part.as_dict()


def format_report(figures: dict[str, Any]) -> str:
    """The figures as text, one part a line."""
    lines = ["e-stop (goals: 1 tick to hold, ESTOP frame <= 5 ms, round trip <= 100 ms)"]
    for name, f in figures.items():
        text = [f"{name:8s} {f['stops']} stops, {f['unacknowledged']} unacknowledged, held by "
                f"{f['held_by']}"]
        if "ticks_p50" in f:
            text.append(f"receipt -> held {f['ticks_p50']:.0f}/{f['ticks_p99']:.0f} ticks "
                        "p50/p99")
        if "device_ms_p50" in f:
            text.append(f"receipt -> device ESTOP {f['device_ms_p50']:.2f}/"
                        f"{f['device_ms_p99']:.2f} ms")
        if "round_trip_ms_p50" in f:
            text.append(f"estop -> ack {f['round_trip_ms_p50']:.1f}/"
                        f"{f['round_trip_ms_p99']:.1f} ms")
        lines.append("; ".join(text))
    return "\n".join(lines)
