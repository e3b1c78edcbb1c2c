"""The emulator's command-line options, shared by ``hoapstack emulate`` and
``python -m hoapstack.hal.emulator``.

:func:`add_arguments` adds them to a parser; :func:`config_from_args` turns the
parsed values into an :class:`~hoapstack.hal.emulator.assembly.EmulatorConfig`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from hoapstack.argtypes import positive_float, positive_int
from hoapstack.hal.emulator.assembly import PLANTS, TARGETS, EmulatorConfig
from hoapstack.hal.emulator.exceptions import EmulatorError
from hoapstack.hal.emulator.runner import FAULTS, FaultSpec
from hoapstack.hal.wire.protocol import PROTOCOL_VERSION


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the emulator's options to ``p``."""
    p.add_argument("--link", required=True, help="path of the symlink to the pty's slave side")
    p.add_argument("--plant", choices=PLANTS, default="kinematic",
                   help="what moves behind the protocol (default: kinematic)")
    p.add_argument("--fault", choices=FAULTS, default="none", help="link fault to inject")
    p.add_argument("--fault-rate", type=positive_float, default=0.05,
                   help="probability per answer of drop/corrupt/delay (default 0.05)")
    p.add_argument("--fault-after", type=positive_int, default=1000,
                   help="disconnect after this many commands (default 1000)")
    p.add_argument("--fault-duration", type=positive_float, default=0.5,
                   help="disconnect: seconds before the cable comes back (default 0.5)")
    p.add_argument("--fault-delay", type=positive_float, default=0.005,
                   help="delay: seconds an answer is held back (default 0.005)")
    p.add_argument("--seed", type=int, default=0, help="seed of the fault draws")
    p.add_argument("--posture", default="crouched", help="starting posture (calibration name)")
    p.add_argument("--calibration", help="the device's calibration file (default: the robot's)")
    p.add_argument("--protocol-version", type=positive_int, default=PROTOCOL_VERSION,
                   help=f"protocol version to speak (default {PROTOCOL_VERSION}; another one "
                        "plays a mismatched firmware)")
    p.add_argument("--plant-error", default="nominal", metavar="PRESET",
                   help="the DART plant differs from the model by this preset of "
                        "hoapstack.hal.plant_errors (e.g. reality_gap; default nominal)")
    p.add_argument("--plant-seed", type=int, metavar="N",
                   help="seed of the DART plant's sensor noise (default: the preset's)")
    p.add_argument("--target", choices=TARGETS, default="ball",
                   help="what stands in front of the DART plant's fist: ball (on a stand) or "
                        "car (a 50 g toy car on a table; default ball)")
    p.add_argument("--target-at", type=_point, metavar="X,Y,Z",
                   help="where it stands: the ball's centre or the car's bumper [m], world "
                        "(default: the DART backend's ball position)")
    p.add_argument("--target-radius", type=positive_float, metavar="R",
                   help="the ball's (car bumper's) radius [m] (default 0.02)")
    p.add_argument("--report", type=Path, metavar="FILE",
                   help="DART plant: when stopped, write what was measured of the target "
                        "(its peak speed after the punch, a CoM trace) as JSON to FILE")
    p.add_argument("--max-seconds", type=positive_float, help="stop after this long")
    p.add_argument("--json", action="store_true", help="print a JSON summary when stopped")


def config_from_args(args: argparse.Namespace) -> EmulatorConfig:
    """The :class:`EmulatorConfig` that parsed options describe."""
    if args.fault_rate > 1:
        raise EmulatorError(f"--fault-rate must be <= 1, got {args.fault_rate}")
    fault = FaultSpec(args.fault, args.fault_rate, args.fault_after, args.fault_duration,
                      args.fault_delay, args.seed)
    return EmulatorConfig(args.link, args.plant, fault, args.posture, args.calibration,
                          args.protocol_version, args.plant_error, args.plant_seed,
                          args.target, args.target_at, args.target_radius, args.report)


def _point(text: str) -> tuple[float, float, float]:
    """X,Y,Z [m] from the command line."""
    try:
        x, y, z = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y,Z in metres, got {text!r}") from None
    return x, y, z
