"""A HOAP-2 device emulator on a real pseudo-terminal.

Example::

    hoapstack emulate --link /tmp/hoap2 --plant kinematic &
    hoapstack sim --backend hoap2 --port /tmp/hoap2 --duration 5 --json

:class:`Emulator` opens a pty (``os.openpty``, raw mode: no echo, no line
editing), points a symlink at its slave side, and serves the protocol on the
master side with a :class:`~hoapstack.hal.emulator.firmware.Firmware` in front of a plant.
One received command is one plant tick (lock-step), so the host's loop sets
the pace. While the host is away (its commands stop, or the cable fault below)
the device runs its plant on its own 1 ms clock, holding.

Faults (:class:`FaultSpec`) make the link bad on purpose:

- ``drop``: each answer is lost with probability ``rate``;
- ``corrupt``: each answer has a byte flipped, or garbage sent before it, with
  probability ``rate``;
- ``delay``: each answer is held back ``delay`` seconds with probability ``rate``;
- ``disconnect``: after ``after`` commands the cable is pulled: nothing is
  answered for ``duration`` seconds, then a new pty appears at the same link
  (a USB adapter enumerating again).
"""

from __future__ import annotations

import logging
import os
import random
import time
import tty
from dataclasses import dataclass
from pathlib import Path

from hoapstack.hal.emulator.exceptions import EmulatorError
from hoapstack.hal.emulator.firmware import Firmware
from hoapstack.hal.wire import protocol as P
from hoapstack.hal.wire.link import FdPort, Link

log = logging.getLogger(__name__)
FAULTS = ("none", "drop", "corrupt", "delay", "disconnect")


@dataclass(frozen=True, slots=True)
class FaultSpec:
    """A link fault to inject (see the module docstring); times in [s].

    Attributes:
        kind: one of :data:`FAULTS`.
        rate: probability per answer of a drop, corruption or delay, in [0, 1].
        after: disconnect after this many commands.
        duration: disconnect: time until the cable comes back [s].
        delay: delay: how long an answer is held back [s].
        seed: seed of the fault draws.
    """

    kind: str = "none"
    rate: float = 0.05
    after: int = 1000
    duration: float = 0.5
    delay: float = 0.005
    seed: int = 0

    def __post_init__(self) -> None:
        if self.kind not in FAULTS:
            raise EmulatorError(f"unknown fault {self.kind!r}; valid: {', '.join(FAULTS)}")
        if not 0.0 <= self.rate <= 1.0:
            raise EmulatorError(f"fault rate must be within [0, 1], got {self.rate}")


@dataclass(frozen=True, slots=True)
class EmulatorStats:
    """What an emulator run did."""

    commands: int
    replies: int
    ticks: int
    dropped: int
    corrupted: int
    delayed: int
    disconnects: int
    limit_faults: int
    link: dict[str, int]
    start_truth: dict | None = None
    truth: dict | None = None
    estop_times: tuple[float, ...] = ()
    """``time.monotonic()`` of each engaging ESTOP frame's receipt [s] (one clock for every
    process of this host: a host measures its e-stop's latency against it)."""
    device: dict | None = None
    """The device's state at the end: ``servo_on``, ``estop``, ``status`` bits."""


class Emulator:
    """Serve the HOAP-2 protocol on a pty symlinked at ``link``.

    Args:
        link: path of the symlink to create (replaced if it is a stale symlink).
        firmware: the device state machine and its plant.
        fault: a link fault to inject.
        version: protocol version the device speaks (another one plays an old firmware).
    """

    def __init__(self, link: str | Path, firmware: Firmware, fault: FaultSpec = FaultSpec(),
                 version: int = P.PROTOCOL_VERSION):
        self.link_path = Path(link)
        self.firmware, self.fault, self.version = firmware, fault, version
        self._rng = random.Random(fault.seed)
        self._stop = False
        self._master = self._slave = -1
        self.pty_name = ""
        self._counts = dict(commands=0, replies=0, dropped=0, corrupted=0, delayed=0,
                            disconnects=0)
        self._silent_until: float | None = None
        self._start_truth = firmware.plant.truth()
        if self.link_path.exists() and not self.link_path.is_symlink():
            raise FileExistsError(f"{self.link_path} exists and is not a symlink")
        if not self.link_path.parent.is_dir():
            raise FileNotFoundError(f"directory {self.link_path.parent} does not exist")
        self._open_pty()
        self.link = Link(FdPort(self._master), version=version)

    # -- pty -----------------------------------------------------------------------
    def _open_pty(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)  # binary frames: no echo, no CR/LF mapping, no signals
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        self.pty_name = os.ttyname(slave)
        tmp = self.link_path.with_name(f".{self.link_path.name}.{os.getpid()}")
        try:
            if tmp.is_symlink():
                tmp.unlink()
            os.symlink(self.pty_name, tmp)
            os.replace(tmp, self.link_path)  # atomic: a host never sees a missing link
        except OSError:
            self._close_pty()
            raise
        log.info("emulator: %s -> %s", self.link_path, self.pty_name)

    def _close_pty(self) -> None:
        for fd in (self._master, self._slave):
            if fd >= 0:
                os.close(fd)
        self._master = self._slave = -1

    def _replug(self) -> None:
        """The cable comes back: a new pty at the same link, a fresh decoder."""
        self._close_pty()
        self._open_pty()
        self.link = Link(FdPort(self._master), version=self.version,
                         counters=self.link.counters)

    # -- loop ----------------------------------------------------------------------
    def stop(self) -> None:
        """Ask :meth:`run` to return (safe from a signal handler)."""
        self._stop = True

    def run(self, max_seconds: float | None = None) -> EmulatorStats:
        """Serve until :meth:`stop` (or ``max_seconds``); removes the link on the way out.

        The returned stats carry the plant's ground truth at the start and the end
        (DART plant), so a test can judge the robot by its physics, not its reports.
        """
        end = time.monotonic() + max_seconds if max_seconds is not None else None
        try:
            while not self._stop and (end is None or time.monotonic() < end):
                self.serve_once()
        finally:
            self.close()
        return self.stats()

    def serve_once(self) -> None:
        """Wait up to 1 ms (50 ms when idle) for commands and answer them."""
        now = time.monotonic()
        if self._silent_until is not None:
            self._silence(now, self._silent_until)
            return
        free = self.firmware.servo_on and self.firmware.status & (P.Status.HOLDING |
                                                               P.Status.POWERED_DOWN)
        errors = self.link.counters.version_errors
        messages = self.link.poll(0.001 if free or self.firmware.servo_on else 0.05)
        now = time.monotonic()
        if self.link.counters.version_errors != errors:  # tell the host what we speak
            self._send([self.firmware.version(self.version)])
        for seq, msg in messages:
            self._counts["commands"] += 1
            self._send(self.firmware.handle(seq, msg, now))
            if (self.fault.kind == "disconnect" and self._counts["commands"] == self.fault.after):
                self._counts["disconnects"] += 1
                self._silent_until = time.monotonic() + self.fault.duration
                log.info("emulator: cable pulled for %.3f s", self.fault.duration)
                return
        self._send(self.firmware.check_watchdog(now))
        if not messages and free:
            self.firmware.free_tick()

    def _silence(self, now: float, until: float) -> None:
        """Cable pulled until ``until`` [s]: the device runs on its own clock; nothing crosses
        the wire."""
        try:
            os.read(self._master, 4096)
        except OSError:
            pass
        self.firmware.check_watchdog(now)
        self.firmware.free_tick()
        time.sleep(0.001)
        if now >= until:
            self._silent_until = None
            self._replug()
            log.info("emulator: cable back, %s -> %s", self.link_path, self.pty_name)

    def _send(self, messages: list[P.Message]) -> None:
        for msg in messages:
            kind = self.fault.kind
            hit = kind in ("drop", "corrupt", "delay") and self._rng.random() < self.fault.rate
            if hit and kind == "drop":
                self._counts["dropped"] += 1
                self.link.tx_seq = (self.link.tx_seq + 1) & 0xFFFF  # lost on the wire
                continue
            data = P.encode(msg, self.link.tx_seq, self.version)
            self.link.tx_seq = (self.link.tx_seq + 1) & 0xFFFF
            if hit and kind == "corrupt":
                data = self._corrupt(data)
            elif hit and kind == "delay":
                self._counts["delayed"] += 1
                time.sleep(self.fault.delay)
            self.link.port.write(data)
            self._counts["replies"] += 1

    def _corrupt(self, data: bytes) -> bytes:
        self._counts["corrupted"] += 1
        rng = self._rng
        if rng.random() < 0.5:
            # garbage on the line before a good frame; its first byte is not an (idle) zero,
            # so every corruption damages at least one chunk the host must reject
            noise = bytes([rng.randrange(1, 256)] + [rng.randrange(256)
                                                      for _ in range(rng.randrange(40))])
            return noise + data
        buf = bytearray(data)
        i = rng.randrange(len(buf) - 1)  # keep the delimiter: the next frame stays in step
        buf[i] ^= 1 << rng.randrange(8)
        return bytes(buf)

    def stats(self) -> EmulatorStats:
        c = self._counts
        return EmulatorStats(c["commands"], c["replies"], self.firmware.ticks, c["dropped"],
                             c["corrupted"], c["delayed"], c["disconnects"],
                             self.firmware.limit_faults, self.link.counters.as_dict(),
                             self._start_truth, self.firmware.plant.truth(),
                             tuple(self.firmware.estop_times), self._device())

    def _device(self) -> dict:
        fw = self.firmware
        status = fw.status | (P.Status.SERVO_ON if fw.servo_on else 0)
        return {"servo_on": bool(fw.servo_on), "estop": bool(fw.estop), "status": int(status)}

    def close(self) -> None:
        """Remove the link (if it is still ours) and close the pty."""
        try:
            if self.link_path.is_symlink() and os.readlink(self.link_path) == self.pty_name:
                self.link_path.unlink()
        except OSError:
            pass
        self._close_pty()
