"""Real-time options for the host loop, and loop statistics kept as data.

:func:`apply_rt` asks the kernel for what :class:`RtOptions` names: a
SCHED_FIFO priority, locked memory (``mlockall``, so that a page fault never
stalls a tick) and a CPU set. Each request the system refuses becomes a clear
warning, logged and returned, and the loop runs on without it: a laptop
without ``CAP_SYS_NICE`` can still drive the emulator.

:class:`LoopStats` records, per tick k with start time t_k,

.. math::

    T_k = t_k - t_{k-1} \\quad (\\text{period}), \\qquad
    E_k = t^{done}_k - t_k \\quad (\\text{execution time}),

and counts an overrun whenever E_k > dt (the tick's work missed its period).
The last ``capacity`` samples are kept for percentiles.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging
import os
from dataclasses import dataclass

import numpy as np

log = logging.getLogger(__name__)

MCL_CURRENT, MCL_FUTURE = 1, 2


@dataclass(frozen=True, slots=True)
class RtOptions:
    """What to ask of the kernel for the 1 kHz loop.

    Attributes:
        priority: SCHED_FIFO priority 1..99, or None to keep normal scheduling.
        lock_memory: mlockall(MCL_CURRENT | MCL_FUTURE).
        cpus: CPU indices to pin the process to, or None.
    """

    priority: int | None = None
    lock_memory: bool = False
    cpus: tuple[int, ...] | None = None


@dataclass(frozen=True, slots=True)
class RtReport:
    """What :func:`apply_rt` got: ``applied`` names what took effect, ``warnings`` what did not."""

    applied: tuple[str, ...]
    warnings: tuple[str, ...]


def apply_rt(options: RtOptions) -> RtReport:
    """Apply ``options`` to the calling process; never raises for a refused request."""
    applied: list[str] = []
    warnings: list[str] = []
    if options.priority is not None:
        _try(applied, warnings, f"SCHED_FIFO priority {options.priority}",
             lambda: os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(options.priority)),
             "needs CAP_SYS_NICE or an rtprio limit (/etc/security/limits.conf)")
    if options.lock_memory:
        _try(applied, warnings, "mlockall", _mlockall,
             "needs CAP_IPC_LOCK or a memlock limit large enough (ulimit -l)")
    if options.cpus is not None:
        _try(applied, warnings, f"CPU affinity {list(options.cpus)}",
             lambda: os.sched_setaffinity(0, set(options.cpus)),
             f"available CPUs: {sorted(os.sched_getaffinity(0))}")
    for w in warnings:
        log.warning(w)
    return RtReport(tuple(applied), tuple(warnings))


def _try(applied: list[str], warnings: list[str], what: str, fn, hint: str) -> None:
    try:
        fn()
        applied.append(what)
    except (OSError, ValueError, AttributeError) as err:
        reason = err.strerror if isinstance(err, OSError) and err.strerror else str(err)
        warnings.append(f"real-time: {what} not applied ({reason}; {hint}); "
                        "running without it")


def _mlockall() -> None:
    libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
    if libc.mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
        errno = ctypes.get_errno()
        raise OSError(errno, os.strerror(errno))


@dataclass(frozen=True, slots=True)
class LoopSummary:
    """Loop statistics over the kept samples; times in [us].

    Attributes:
        ticks: ticks recorded in all.
        overruns: ticks whose execution time exceeded the period budget.
        period_p50_us, period_p99_us, period_max_us: tick period T_k.
        exec_p50_us, exec_p99_us, exec_max_us: execution time E_k.
        budget_us: the period budget dt.
    """

    ticks: int
    overruns: int
    period_p50_us: float
    period_p99_us: float
    period_max_us: float
    exec_p50_us: float
    exec_p99_us: float
    exec_max_us: float
    budget_us: float

    def as_dict(self) -> dict[str, float]:
        return {name: getattr(self, name) for name in self.__slots__}


class LoopStats:
    """Period, execution time and overruns of a fixed-rate loop.

    Args:
        dt: the period budget [s].
        capacity: samples kept for percentiles (a ring).
    """

    def __init__(self, dt: float, capacity: int = 65536):
        self.dt = dt
        self.ticks = 0
        self.overruns = 0
        self._period = np.zeros(capacity)
        self._exec = np.zeros(capacity)
        self._last_start: float | None = None

    def record(self, start: float, done: float) -> None:
        """One tick that started at ``start`` and finished its work at ``done`` [s]."""
        i = self.ticks % len(self._exec)
        self._exec[i] = done - start
        self._period[i] = start - self._last_start if self._last_start is not None else np.nan
        self._last_start = start
        self.ticks += 1
        if done - start > self.dt:
            self.overruns += 1

    def summary(self) -> LoopSummary:
        n = min(self.ticks, len(self._exec))
        ex = self._exec[:n] * 1e6
        per = self._period[:n] * 1e6
        per = per[np.isfinite(per)]

        def pct(a: np.ndarray, p: float) -> float:
            return float(np.percentile(a, p)) if a.size else float("nan")

        return LoopSummary(self.ticks, self.overruns, pct(per, 50), pct(per, 99),
                           float(per.max()) if per.size else float("nan"),
                           pct(ex, 50), pct(ex, 99), float(ex.max()) if ex.size else float("nan"),
                           self.dt * 1e6)
