"""The recorder the control loop talks to: a few microseconds per tick, the rest elsewhere.

Example::

    rec = Recorder("run.mcap", model, RecorderConfig(robot_id="hoap2"),
                   configuration={"controller": "wholebody"})
    with rec:
        frame = robot.read()
        for _ in range(n):
            sent = law(frame)
            applied = robot.write(sent)
            rec.tick(frame, sent, applied, wholebody_internals(law.controller))
            robot.step()
            frame = robot.read()

Three modes (``RecorderConfig.mode``), chosen by measurement (``hoapstack bench mcap``,
docs/recording.md):

- ``process``: :meth:`Recorder.tick` copies the tick into one row of a
  shared-memory ring (:mod:`.ring`); a child process encodes, computes transforms,
  compresses and writes. The child has its own interpreter, so it never holds the
  control thread's GIL. A full ring drops the tick (never blocks the control thread):
  the gap shows in the sequence numbers.
- ``feeder`` (default): :meth:`Recorder.tick` queues references (and one copy of the controller's
  internals); a thread in this process copies them into the ring every 2 ms, the child
  does the rest. The cheapest call, at the price of the feeder's short GIL bursts.
- ``thread``: :meth:`Recorder.tick` queues references; a thread in this process packs,
  encodes and writes. No child process, but the writer holds the GIL for most of the
  ~0.2 ms of work per tick, which delays the control loop.

The other channels (:meth:`message`, :meth:`command`, :meth:`event`) take the CDR bytes
a node already has and go through a queue in every mode.
"""

from __future__ import annotations

import collections
import os
import pickle
import queue
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hoapstack.deploy.messages import ComVelocityCommand, Event
from hoapstack.deploy.record import channels as ch
from hoapstack.deploy.record.child import read_frame, write_frame
from hoapstack.deploy.record.layout import N_SCALARS, WIDTH, pack
from hoapstack.deploy.record.log_messages import CommandReceipt
from hoapstack.deploy.record.metadata import collect
from hoapstack.deploy.record.ring import TickRing
from hoapstack.deploy.record.sink import RecordingError, SinkConfig
from hoapstack.deploy.record.worker import KNOWN_TYPES, RecordingWorker, WorkerSetup
from hoapstack.deploy.schema import Message
from hoapstack.paths import default_calibration

CLOSE_TIMEOUT = 30.0  # [s] longest wait for the writer to drain and finish the file
FEED_PERIOD = 0.002  # [s] the feeder thread's period: short, so each GIL burst is short
MODES = ("process", "feeder", "thread")


@dataclass(frozen=True, slots=True)
class RecorderConfig:
    """What and how to record.

    Attributes:
        robot_id: robot id in every message header.
        mode: "process", "feeder" or "thread" (module docstring).
        ring_ticks: ticks the ring holds (process and feeder modes): 2048 = 2 s of slack; small, so
            the slots the control thread writes stay in the caches.
        tf_rate: transforms per second [Hz] (0: none); a divisor of 1000.
        sink: compression and chunking.
    """

    robot_id: str = "hoap2"
    mode: str = "feeder"
    ring_ticks: int = 2048
    tf_rate: int = 100
    sink: SinkConfig = SinkConfig()

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise RecordingError(f"recorder mode must be one of {', '.join(MODES)}, "
                                 f"got {self.mode!r}")
        if self.tf_rate and 1000 % self.tf_rate:
            raise RecordingError(f"tf_rate must divide 1000 Hz, got {self.tf_rate}")


def _ns(t: float) -> int:
    return int(round(t * 1e9))


class Recorder:
    """Records one run to an MCAP file; see the module docstring.

    Args:
        path: the output file.
        model: the robot model (its URDF is recorded and hashed).
        config: what and how.
        configuration: the caller's full configuration (a metadata record).
        policy: the policy file (learned.npz) when one drives the robot, for its hash.
        calibration: the calibration file (hash); the robot's default when None.
    """

    def __init__(self, path: str | Path, model, config: RecorderConfig = RecorderConfig(),
                 configuration: dict[str, Any] | None = None, policy: Path | None = None,
                 calibration: Path | None = None):
        self.path, self.config = Path(path), config
        urdf = Path(model.urdf_path)
        schemas = {name: t.SCHEMA_VERSION for name, t in KNOWN_TYPES.items()}
        meta = collect(config.robot_id, urdf, calibration or default_calibration(), policy,
                       configuration, schemas)
        self._setup = WorkerSetup(str(self.path), config.robot_id, config.sink, meta,
                                  urdf.read_text(), str(urdf),
                                  1000 // config.tf_rate if config.tf_rate else 0)
        self._tick = 0
        self.dropped = 0
        self.stats: dict | None = None
        self._closed = False
        self._ring: TickRing | None = None
        self._direct: TickRing | None = None  # the ring tick() writes itself (process mode)
        self._proc: Any = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._deque: collections.deque = collections.deque()
        self._queue: queue.SimpleQueue = queue.SimpleQueue()

    # -- lifecycle -----------------------------------------------------------------
    def start(self) -> Recorder:
        """Open the file and start the writer (child process or thread)."""
        if self.config.mode in ("process", "feeder"):
            self._ring = TickRing.create(self.config.ring_ticks, WIDTH)
            root = os.path.dirname(os.path.dirname(os.path.abspath(
                sys.modules["hoapstack"].__file__ or "")))
            env = dict(os.environ, PYTHONPATH=os.pathsep.join(
                [root, os.environ.get("PYTHONPATH", "")]))
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "hoapstack.deploy.record.child", self._ring.name,
                 str(self.config.ring_ticks)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                env=env)
            assert self._proc.stdin is not None and self._proc.stdout is not None
            write_frame(self._proc.stdin, self._setup)
            if self.config.mode == "process":
                self._direct = self._ring
            try:
                hello = read_frame(self._proc.stdout, CLOSE_TIMEOUT)
            except (TimeoutError, EOFError):
                hello = {"error": f"{self.path}: the recorder process did not start"}
            if not isinstance(hello, dict) or "error" in hello:
                self._proc.kill()
                self._proc.wait(5.0)
                self._ring.close(unlink=True)
                self._ring = None
                why = hello.get("error") if isinstance(hello, dict) else hello
                raise RecordingError(str(why))
            self._thread = threading.Thread(target=self._feed, name="hoapstack-recorder-feed",
                                            daemon=True)
            self._thread.start()
        else:
            ready: queue.SimpleQueue = queue.SimpleQueue()
            self._thread = threading.Thread(target=self._thread_main, args=(ready,),
                                            name="hoapstack-recorder", daemon=True)
            self._thread.start()
            err = ready.get(timeout=CLOSE_TIMEOUT)
            if err is not None:
                raise err
        return self

    def __enter__(self) -> Recorder:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def next_tick(self) -> int:
        """The tick index the next :meth:`tick` call records (its ``seq``)."""
        return self._tick

    @property
    def backlog(self) -> int:
        """Ticks recorded and not yet taken by the writer (queued, and in the ring). A
        lock-stepped loop, which has no deadline, can wait while it is high instead of
        outrunning the writer into dropped ticks; a real-time loop never waits."""
        ring = self._ring.backlog if self._ring is not None else 0
        return len(self._deque) + ring

    def wait_for_writer(self, timeout: float = CLOSE_TIMEOUT) -> bool:
        """Wait while the backlog is above half the ring: a lock-stepped loop's pause, so
        that a slow writer slows the run instead of losing ticks. Returns False when it
        gave up (after ``timeout`` [s], or the writer is gone: :meth:`close` reports it)."""
        limit = self.config.ring_ticks // 2
        deadline = time.monotonic() + timeout
        while self.backlog > limit:
            if not self._writer_alive() or time.monotonic() > deadline:
                return False
            time.sleep(0.001)
        return True

    def _writer_alive(self) -> bool:
        if self._proc is not None:
            return self._proc.poll() is None
        return self._thread is not None and self._thread.is_alive()

    @property
    def pid(self) -> int | None:
        """The child process's id (process mode), e.g. to watch it."""
        return self._proc.pid if self._proc is not None else None

    # -- the control thread ------------------------------------------------------------
    def tick(self, frame, sent, applied, control=None) -> None:
        """Record one control tick; only copies (process) or references (thread).

        Args:
            frame: the sensor frame the controller saw.
            sent: the command the controller returned.
            applied: the command the backend applied (``Backend.write``'s result).
            control: the controller's internals, e.g. :func:`.layout.wholebody_internals`.
        """
        k = self._tick
        self._tick = k + 1
        ring = self._direct
        if ring is not None:
            row = ring.slot()
            if row is None:
                self.dropped += 1
                return
            pack(row, k, frame, sent, applied, control)
            ring.commit()
            return
        # the internals are live controller arrays: the one copy made on this thread
        # (one concatenate: pack takes the arrays' values in order, however they are split)
        snap = None if control is None else (*control[:N_SCALARS],
                                                np.concatenate(control[N_SCALARS:]))
        self._deque.append((k, frame, sent, applied, snap))

    # -- other channels (any thread) ---------------------------------------------------
    def message(self, topic: str, type_name: str, data: bytes, log_time: float,
                publish_time: float | None = None) -> None:
        """Record a message's CDR bytes on ``topic`` at robot time ``log_time`` [s]."""
        self._queue.put((topic, type_name, _ns(log_time),
                         _ns(publish_time if publish_time is not None else log_time), data))

    def record(self, topic: str, msg: Message, log_time: float) -> None:
        """Record a message object (encodes it here: for low-rate channels only)."""
        self.message(topic, msg.NAME, msg.encode(), log_time, msg.stamp)

    def command(self, data: bytes, msg: ComVelocityCommand, received: float,
                accepted: bool = True, age: float | None = None) -> None:
        """Record a received command (its bytes as received) and its receipt and age.

        ``age`` [s] defaults to ``received - msg.stamp``; give it when the stamp is on
        another clock than ``received`` (wall clock stamps, simulated robot time).
        """
        self.message(ch.COMMAND, msg.NAME, data, received, msg.stamp)
        receipt = CommandReceipt(self.config.robot_id, msg.seq, received, msg.seq, received,
                                 received - msg.stamp if age is None else age, accepted)
        self.record(ch.COMMAND_RECEIPT, receipt, received)

    def event(self, msg: Event, log_time: float) -> None:
        """Record an event (``/events`` and ``/rosout``)."""
        self.record(ch.EVENTS, msg, log_time)

    # -- shutdown ------------------------------------------------------------------
    def close(self) -> dict:
        """Drain, finish the file and stop the writer; returns the writer's counts.

        Raises:
            RecordingError: the writer died (the file is then as it left it: see
                ``hoapstack log recover``).
        """
        if self._closed:
            return self.stats or {}
        self._closed = True
        try:
            if self._proc is not None:
                self._close_process()
            elif self._thread is not None:
                self._stop.set()
                self._thread.join(CLOSE_TIMEOUT)
                if self.stats is None:
                    raise RecordingError(f"{self.path}: the recorder thread did not finish")
        finally:
            if self._ring is not None:
                self._ring.close(unlink=True)
        stats = self.stats or {}
        stats["dropped_ticks"] = self.dropped
        return stats

    def _close_process(self) -> None:
        self._stop.set()
        assert self._thread is not None
        self._thread.join(CLOSE_TIMEOUT)  # the feeder sends the rest, then the end frame
        proc = self._proc
        try:
            out, _ = proc.communicate(timeout=CLOSE_TIMEOUT)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, _ = proc.communicate(timeout=5.0)
        except (BrokenPipeError, ValueError):
            out = b""
        if proc.returncode != 0 or len(out) < 4:
            raise RecordingError(f"{self.path}: the recorder process ended with code "
                                 f"{proc.returncode} before finishing the file")
        self.stats = pickle.loads(out[4:])

    def _feed(self) -> None:
        """Process and feeder modes: send the low-rate messages to the child in batches;
        feeder mode: also copy the queued ticks into the ring."""
        stdin = self._proc.stdin
        ring = self._ring if self.config.mode == "feeder" else None
        while True:
            stopping = self._stop.wait(FEED_PERIOD)
            if ring is not None:
                self._pack_queued(ring, wait=stopping)
            batch = []
            while True:
                try:
                    batch.append(self._queue.get_nowait())
                except queue.Empty:
                    break
            try:
                if batch:
                    write_frame(stdin, batch)
                if stopping:
                    write_frame(stdin, [])
                    return
            except (BrokenPipeError, OSError):
                return  # the child is gone; close() reports it

    def _pack_queued(self, ring: TickRing, wait: bool) -> None:
        """Copy the ticks tick() queued into the ring; a full ring drops them, unless
        closing (``wait``), when the child is given time to make room."""
        deadline = time.monotonic() + CLOSE_TIMEOUT
        while self._deque:
            row = ring.slot()
            if row is None:
                if wait and time.monotonic() < deadline and self._proc.poll() is None:
                    time.sleep(0.001)
                    continue
                self._deque.popleft()
                self.dropped += 1
                continue
            pack(row, *self._deque.popleft())
            ring.commit()

    def _thread_main(self, ready: queue.SimpleQueue) -> None:
        try:
            worker = RecordingWorker(self._setup)
        except Exception as err:  # reported to start(), which raises it
            ready.put(err)
            return
        ready.put(None)
        rows = np.zeros((256, WIDTH))
        while True:
            stopping = self._stop.is_set()
            n = 0
            while self._deque and n < len(rows):
                k, frame, sent, applied, snap = self._deque.popleft()
                pack(rows[n], k, frame, sent, applied, snap)
                n += 1
            if n:
                worker.rows(rows[:n])
            while True:
                try:
                    worker.payload(*self._queue.get_nowait())
                except queue.Empty:
                    break
            if stopping and not self._deque:
                break
            if not n:
                worker.idle()
                self._stop.wait(0.002)
        self.stats = worker.close()
