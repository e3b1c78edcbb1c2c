"""The serial backend's settings: the port, the watchdogs, what a fault does, RT options,
the feed-forward lead of its position-only wire.

Example::

    SerialBackend(config=SerialConfig(port="/dev/ttyUSB0", deadline=0.02))
    make_backend("hoap2", port="/tmp/hoap2")          # the same through the registry
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass

from hoapstack.argtypes import finite_float, int_in_range, positive_float
from hoapstack.calibration import Calibration
from hoapstack.hal.config import BackendConfig, option
from hoapstack.hal.exceptions import HalError
from hoapstack.hal.serial.rt import RtOptions

ON_LOSS_CHOICES = ("hold", "power_down")
# k_d/k_p [s] of the servos behind the wire: the emulator's DART plant (5 / 400 N m s/rad per
# N m/rad, hal/dart/servo.py). The calibration's [servo] gains (40, 0.2: 5 ms) are the real
# robot's nominal ones and are not what the emulator runs; identify the real robot's lead from
# a step response and pass --feed-forward-lead.
DEFAULT_FEED_FORWARD_LEAD = 0.0125
MAX_FEED_FORWARD_LEAD = 0.1


def cpu_list(text: str) -> tuple[int, ...]:
    """Parse comma-separated CPU indices, e.g. ``1`` or ``0,1``."""
    try:
        cpus = tuple(int(c) for c in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected CPU indices like 0,1, got {text!r}") from None
    if not cpus or min(cpus) < 0:
        raise argparse.ArgumentTypeError(f"CPU indices must be >= 0, got {text!r}")
    return cpus


rt_priority = int_in_range(1, 99)
"""A SCHED_FIFO priority, 1..99."""


@dataclass(frozen=True, slots=True)
class SerialConfig(BackendConfig):
    """How the host talks to a HOAP-2 over its serial line.

    Attributes:
        port: device path or pyserial URL (required).
        baud: line rate [bit/s]; 1 kHz STATE + TARGET need about 2.3 Mbit/s.
        calibration: the robot's calibration; the default file when None.
        deadline: host watchdog: longest time without a valid STATE [s].
        timeout: wait for one answer before asking again [s].
        retries: repeats of a command per tick.
        on_loss: "hold" or "power_down": what the servos do on a fault.
        device_deadline: the device's own watchdog [s]; when None, looser than the host's
            (max(0.1, 2 deadline)) so that the host notices a dead link first.
        handshake_timeout: wait for the answer to HELLO [s], per attempt.
        realtime: wait for the 1 ms period in ``step`` (deployment); False runs as fast
            as the link answers (lock-step against the emulator).
        rt_priority, lock_memory, cpus: real-time options applied on configure
            (:class:`~hoapstack.hal.serial.rt.RtOptions`).
        feed_forward_lead: k_d/k_p of the robot's position servos [s]. The wire carries
            positions only, so a command's feed-forward velocity q'_ff is dropped; a runner
            that wants its effect sends q_t + lead q'_ff instead, the same servo torque
            k_p (q_t + (k_d/k_p) q'_ff - q) - k_d q' = k_p (q_t - q) + k_d (q'_ff - q')
            (:class:`~hoapstack.hal.capabilities.PositionOnly`; 0 sends q_t alone).
    """

    port: str | None = option(None, help="serial device or pyserial URL (e.g. the emulator's "
                                         "--link)", metavar="PATH")
    baud: int = option(3_000_000, help="line rate [bit/s]", type=int)
    calibration: Calibration | None = None
    deadline: float = option(0.02, help="watchdog: longest wait for a valid STATE [s]",
                             type=positive_float, metavar="S")
    timeout: float = 0.002
    retries: int = 2
    on_loss: str = option("hold", help="what the servos do on a fault",
                          choices=ON_LOSS_CHOICES)
    device_deadline: float | None = None
    handshake_timeout: float = 0.25
    realtime: bool = option(False, help="pace the loop to the 1 ms period")
    rt_priority: int | None = option(None, help="run the loop under SCHED_FIFO at this "
                                               "priority (warns if refused)",
                                     type=rt_priority, metavar="N")
    lock_memory: bool = option(False, help="mlockall the process (warns if refused)")
    cpus: tuple[int, ...] | None = option(None, help="pin the process to these CPUs, e.g. 1 "
                                                    "or 0,1", type=cpu_list, metavar="LIST")
    feed_forward_lead: float = option(DEFAULT_FEED_FORWARD_LEAD,
                                      help="k_d/k_p of the servos [s]: the feed-forward "
                                           "velocity folded into the position targets "
                                           "(0: none)", type=finite_float, metavar="S")

    def __post_init__(self):
        if not self.port:
            raise HalError("the hoap2 backend needs a port: a device path or pyserial URL "
                           "(--port PATH, e.g. the --link of `hoapstack emulate`)")
        if self.on_loss not in ON_LOSS_CHOICES:
            raise HalError(f"on_loss must be one of {', '.join(ON_LOSS_CHOICES)}, "
                           f"got {self.on_loss!r}")
        lead = self.feed_forward_lead
        if not (math.isfinite(lead) and 0.0 <= lead <= MAX_FEED_FORWARD_LEAD):
            raise HalError(f"feed_forward_lead must be 0..{MAX_FEED_FORWARD_LEAD} s (k_d/k_p "
                           f"of the servos), got {lead!r}")

    @property
    def device_watchdog(self) -> float:
        """The device's watchdog deadline [s]."""
        if self.device_deadline is not None:
            return self.device_deadline
        return max(0.1, 2 * self.deadline)

    @property
    def rt(self) -> RtOptions | None:
        """The real-time options, or None when none is asked for."""
        if self.rt_priority is None and not self.lock_memory and self.cpus is None:
            return None
        return RtOptions(self.rt_priority, self.lock_memory, self.cpus)
