"""The recorder's child process: ``python -m hoapstack.deploy.record.child RING CAPACITY``.

A plain interpreter started with :mod:`subprocess` (not :mod:`multiprocessing`, whose
``spawn`` re-runs the parent's main script, and whose ``fork`` would copy a process that
runs DART and Zenoh threads). The parent writes to the child's stdin, as frames of a
4-byte little-endian length and a pickle: first the
:class:`~.worker.WorkerSetup`, then message tuples for
:meth:`~.worker.RecordingWorker.payload` in batches (lists), and an empty list to finish.
The ticks come through the shared-memory ring (:mod:`.ring`). On finishing, the child
drains the ring, closes the file and writes the counts (a pickled dict) to stdout; a
first frame on stdout says the file is open (``{"ready": True}``) or why not.

The pickles come only from the parent process that started this one.
"""

from __future__ import annotations

import os
import pickle
import selectors
import struct
import sys
import time
from typing import BinaryIO

from hoapstack.deploy.record.layout import WIDTH
from hoapstack.deploy.record.ring import TickRing
from hoapstack.deploy.record.worker import RecordingWorker

POLL = 0.002  # [s] longest sleep with nothing to do: the ring is polled this often
_LEN = struct.Struct("<I")


def read_frame(stream: BinaryIO, timeout: float) -> object:
    """One frame from a pipe, waiting at most ``timeout`` [s] for it to start.

    Raises:
        TimeoutError: nothing came; EOFError: the pipe closed.
    """
    if not _ready(stream, timeout):
        raise TimeoutError(f"no frame within {timeout} s")
    head = stream.read(4)
    if len(head) < 4:
        raise EOFError("pipe closed")
    (n,) = _LEN.unpack(head)
    return pickle.loads(stream.read(n))


def _ready(stream: BinaryIO, timeout: float) -> bool:
    sel = selectors.DefaultSelector()
    sel.register(stream, selectors.EVENT_READ)
    try:
        return bool(sel.select(timeout))
    finally:
        sel.close()


def write_frame(stream: BinaryIO, obj: object) -> None:
    """One length-prefixed pickle frame."""
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(_LEN.pack(len(data)) + data)
    stream.flush()


class _FrameReader:
    """Non-blocking reader of the frames on a pipe."""

    def __init__(self, fd: int):
        self.fd, self.buf = fd, bytearray()
        os.set_blocking(fd, False)
        self.eof = False

    def frames(self) -> list:
        while True:
            try:
                chunk = os.read(self.fd, 1 << 16)
            except BlockingIOError:
                break
            if not chunk:
                self.eof = True
                break
            self.buf.extend(chunk)
        out = []
        while len(self.buf) >= 4:
            (n,) = _LEN.unpack_from(self.buf)
            if len(self.buf) < 4 + n:
                break
            out.append(pickle.loads(bytes(self.buf[4:4 + n])))
            del self.buf[:4 + n]
        return out


def main(argv: list[str]) -> int:
    ring_name, capacity = argv[0], int(argv[1])
    reader = _FrameReader(sys.stdin.fileno())
    sel = selectors.DefaultSelector()
    sel.register(reader.fd, selectors.EVENT_READ)
    setup = None
    while setup is None:
        sel.select(5.0)
        frames = reader.frames()
        if frames:
            setup, pending = frames[0], frames[1:]
        elif reader.eof:
            return 1
    ring = TickRing.attach(ring_name, capacity, WIDTH)
    try:
        try:
            worker = RecordingWorker(setup)
        except Exception as err:  # e.g. the file cannot be written: start() raises it
            write_frame(sys.stdout.buffer, {"error": str(err)})
            return 1
        write_frame(sys.stdout.buffer, {"ready": True})
        stopping = False
        while True:
            rows = ring.take()
            if len(rows):
                worker.rows(rows)
            for batch in pending + reader.frames():
                if not batch:
                    stopping = True
                for item in batch:
                    worker.payload(*item)
            pending = []
            if (stopping or reader.eof) and not len(rows):
                break
            if not len(rows):
                worker.idle()
                time.sleep(POLL)
        stats = worker.close()
    finally:
        ring.close()
    write_frame(sys.stdout.buffer, stats)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
