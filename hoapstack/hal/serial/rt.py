"""Real-time options for the host loop.

:func:`apply_rt` asks the kernel for what :class:`RtOptions` names: a
SCHED_FIFO priority, locked memory (``mlockall``, so that a page fault never
stalls a tick) and a CPU set. Each request the system refuses becomes a clear
warning, logged and returned, and the loop runs on without it: a laptop
without ``CAP_SYS_NICE`` can still drive the emulator.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging
import os
from collections.abc import Callable
from dataclasses import dataclass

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
    priority, cpus = options.priority, options.cpus
    if priority is not None:
        _try(applied, warnings, f"SCHED_FIFO priority {priority}",
             lambda: os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority)),
             "needs CAP_SYS_NICE or an rtprio limit (/etc/security/limits.conf)")
    if options.lock_memory:
        _try(applied, warnings, "mlockall", _mlockall,
             "needs CAP_IPC_LOCK or a memlock limit large enough (ulimit -l)")
    if cpus is not None:
        _try(applied, warnings, f"CPU affinity {list(cpus)}",
             lambda: os.sched_setaffinity(0, set(cpus)),
             f"available CPUs: {sorted(os.sched_getaffinity(0))}")
    for w in warnings:
        log.warning(w)
    return RtReport(tuple(applied), tuple(warnings))


def _try(applied: list[str], warnings: list[str], what: str, fn: Callable[[], object],
         hint: str) -> None:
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
