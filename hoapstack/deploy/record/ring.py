"""A single-producer single-consumer ring of tick rows in shared memory.

Layout of the shared block: 8 int64 counters (``head`` written only by the producer,
``tail`` only by the consumer, the rest spare), then ``capacity`` rows of ``width`` float64.
The producer fills the slot at ``head % capacity`` and then advances ``head``; the
consumer copies rows ``tail..head`` out and then advances ``tail``. Each counter has one
writer, and x86 keeps stores in program order, so a row is complete before the consumer
sees ``head`` pass it. A full ring (``head - tail == capacity``) makes :meth:`slot` return
None: the producer drops that tick rather than wait.
"""

from __future__ import annotations

from multiprocessing import resource_tracker, shared_memory

import numpy as np

HEAD, TAIL = 0, 1
_COUNTERS = 8


class TickRing:
    """The ring over one shared-memory block (see the module docstring)."""

    def __init__(self, shm: shared_memory.SharedMemory, capacity: int, width: int,
                 owner: bool):
        self._shm, self.capacity, self.width, self._owner = shm, capacity, width, owner
        buf = shm.buf
        assert buf is not None
        self._ctr = np.ndarray((_COUNTERS,), dtype=np.int64, buffer=buf)
        self._rows = np.ndarray((capacity, width), dtype=np.float64, buffer=buf,
                                offset=_COUNTERS * 8)
        self._head = 0  # the producer's own copy: no read of shared memory per tick

    @classmethod
    def create(cls, capacity: int, width: int) -> TickRing:
        """A new zeroed ring (the producer side)."""
        size = _COUNTERS * 8 + capacity * width * 8
        ring = cls(shared_memory.SharedMemory(create=True, size=size), capacity, width, True)
        ring._ctr[:] = 0
        return ring

    @classmethod
    def attach(cls, name: str, capacity: int, width: int) -> TickRing:
        """The consumer's view of an existing ring."""
        shm = shared_memory.SharedMemory(name=name)
        # the producer owns the block: the consumer's resource tracker must not unlink it
        # (Python 3.13 has track=False for this)
        resource_tracker.unregister(shm._name, "shared_memory")  # type: ignore[attr-defined]
        return cls(shm, capacity, width, False)

    @property
    def name(self) -> str:
        return self._shm.name

    # -- producer ------------------------------------------------------------------
    def slot(self) -> np.ndarray | None:
        """The row to fill next, or None when the ring is full."""
        h = self._head
        if h - int(self._ctr[TAIL]) >= self.capacity:
            return None
        return self._rows[h % self.capacity]

    def commit(self) -> None:
        """Publish the row :meth:`slot` gave."""
        self._head += 1
        self._ctr[HEAD] = self._head

    @property
    def backlog(self) -> int:
        """Rows published and not yet taken by the consumer."""
        return self._head - int(self._ctr[TAIL])

    # -- consumer ------------------------------------------------------------------
    def take(self, limit: int = 512) -> np.ndarray:
        """Copy out up to ``limit`` published rows and free their slots."""
        tail, head = int(self._ctr[TAIL]), int(self._ctr[HEAD])
        n = min(head - tail, limit)
        if n <= 0:
            return self._rows[:0]
        out = self._rows[np.arange(tail, tail + n) % self.capacity]  # fancy index: a copy
        self._ctr[TAIL] = tail + n
        return out

    def close(self, unlink: bool = False) -> None:
        # drop the numpy views first: SharedMemory.close fails while they hold the buffer
        del self._ctr, self._rows
        self._shm.close()
        if unlink and self._owner:
            self._shm.unlink()
