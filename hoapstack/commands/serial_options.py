"""Command-line options of the serial HOAP-2 backend, shared by the commands that run one.

Example::

    hoapstack sim --backend hoap2 --port /tmp/hoap2 --rt-priority 80 --lock-memory --cpus 1

:func:`add_arguments` adds ``--port``, ``--baud``, the watchdog and the real-time
options; :func:`backend_options` turns them into ``SerialBackend`` keyword
arguments (``realtime`` paces the loop to the 1 ms period).
"""

from __future__ import annotations

import argparse

from hoapstack.commands.common import positive_float
from hoapstack.hal.exceptions import HalError


def cpu_list(text: str) -> tuple[int, ...]:
    """argparse type: comma-separated CPU indices, e.g. ``1`` or ``0,1``."""
    try:
        cpus = tuple(int(c) for c in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected CPU indices like 0,1, got {text!r}") from None
    if not cpus or min(cpus) < 0:
        raise argparse.ArgumentTypeError(f"CPU indices must be >= 0, got {text!r}")
    return cpus


def rt_priority(text: str) -> int:
    """argparse type: a SCHED_FIFO priority 1..99."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if not 1 <= value <= 99:
        raise argparse.ArgumentTypeError(f"SCHED_FIFO priority must be 1..99, got {value}")
    return value


def add_arguments(p) -> None:
    p.add_argument("--port", metavar="PATH",
                   help="hoap2: serial device or pyserial URL (e.g. the emulator's --link)")
    p.add_argument("--baud", type=int, default=3_000_000, help="hoap2: line rate [bit/s]")
    p.add_argument("--deadline", type=positive_float, default=0.02, metavar="S",
                   help="hoap2: watchdog, longest wait for a valid STATE [s] (default 0.02)")
    p.add_argument("--on-loss", choices=("hold", "power_down"), default="hold",
                   help="hoap2: what the servos do on a fault (default hold)")
    p.add_argument("--rt-priority", type=rt_priority, metavar="N",
                   help="hoap2: run the loop under SCHED_FIFO at priority N (warns if refused)")
    p.add_argument("--lock-memory", action="store_true",
                   help="hoap2: mlockall the process (warns if refused)")
    p.add_argument("--cpus", type=cpu_list, metavar="LIST",
                   help="hoap2: pin the process to these CPUs, e.g. 1 or 0,1")


def backend_options(args) -> dict:
    """``SerialBackend`` keyword arguments from parsed ``args``."""
    if not args.port:
        raise HalError("--backend hoap2 needs --port PATH (a device path or pyserial URL, e.g. "
                       "the --link of `hoapstack emulate`)")
    if getattr(args, "model_error", None):
        raise HalError("--model-error needs a simulated robot (--backend dart)")
    return {"port": args.port, "baud": args.baud, "deadline": args.deadline,
            "on_loss": args.on_loss, "realtime": getattr(args, "realtime", False),
            "rt_priority": args.rt_priority, "lock_memory": args.lock_memory, "cpus": args.cpus}
