"""``hoapstack emulate``: a HOAP-2 device emulator on a pseudo-terminal.

Example::

    hoapstack emulate --link /tmp/hoap2 --plant dart &
    hoapstack sim --backend hoap2 --port /tmp/hoap2 --controller wholebody --duration 5 --json
    kill %1      # SIGINT or SIGTERM: stops cleanly and removes /tmp/hoap2

The emulator speaks the wire protocol of ``docs/protocol.md`` on a pty whose
slave side is symlinked at ``--link``; any command taking ``--backend hoap2
--port PATH`` runs against it. It prints ``ready LINK -> PTY`` on stderr once
the link exists, and a summary when it stops (``--json``: one JSON object).
"""

from __future__ import annotations

import argparse
import dataclasses
import signal
import sys

from hoapstack.calibration import load_calibration
from hoapstack.commands.common import positive_float, positive_int, print_json
from hoapstack.exceptions import HoapError
from hoapstack.hal.emulator.firmware import Firmware
from hoapstack.hal.emulator.plants import DartPlant, KinematicPlant
from hoapstack.hal.emulator.runner import FAULTS, Emulator, FaultSpec
from hoapstack.hal.wire.protocol import PROTOCOL_VERSION
from hoapstack.model import Hoap2Model


class EmulatorError(HoapError):
    """The emulator cannot start (link path taken, plant unavailable)."""


def register(sub) -> None:
    p = sub.add_parser("emulate", help="HOAP-2 device emulator on a pseudo-terminal",
                       description="Serve the HOAP-2 wire protocol on a pty symlinked at "
                                   "--link, with a DART or kinematic plant behind it.")
    p.add_argument("--link", required=True, help="path of the symlink to the pty's slave side")
    p.add_argument("--plant", choices=("kinematic", "dart"), default="kinematic",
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
    p.add_argument("--max-seconds", type=positive_float, help="stop after this long")
    p.add_argument("--json", action="store_true", help="print a JSON summary when stopped")
    p.set_defaults(func=run)


def build(args) -> Emulator:
    """The emulator that ``args`` describe (link created, not yet serving)."""
    if args.fault_rate > 1:
        raise EmulatorError(f"--fault-rate must be <= 1, got {args.fault_rate}")
    model = Hoap2Model()
    calibration = load_calibration(model.joint_names, args.calibration)
    q0 = calibration.posture(args.posture)
    plant = make_plant(args.plant, model, q0, args.posture, args.calibration)
    fault = FaultSpec(args.fault, args.fault_rate, args.fault_after, args.fault_duration,
                      args.fault_delay, args.seed)
    try:
        return Emulator(args.link, Firmware(plant, model, calibration), fault,
                        args.protocol_version)
    except OSError as err:
        reason = err.strerror if err.filename else str(err)
        raise EmulatorError(f"cannot create link {args.link}: {reason}") from err


def make_plant(kind: str, model: Hoap2Model, q0, posture: str = "crouched",
               calibration: str | None = None):
    """A kinematic plant in ``q0``, or the DART backend standing in ``posture``, lock-step."""
    if kind == "kinematic":
        return KinematicPlant(model, q0)
    try:
        from hoapstack.hal.dart.backend import DartBackend
    except ModuleNotFoundError as err:
        raise EmulatorError(f"the DART plant needs hoapstack.hal.dart.backend: {err}") from err
    return DartPlant(DartBackend(model, posture=posture, calibration=calibration))


def run(args) -> int:
    emulator = build(args)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: emulator.stop())
    print(f"ready {emulator.link_path} -> {emulator.pty_name}", file=sys.stderr, flush=True)
    stats = emulator.run(args.max_seconds)
    summary = dataclasses.asdict(stats)
    if args.json:
        print_json(summary)
    else:
        print(f"emulator stopped: {stats.commands} commands, {stats.ticks} ticks, "
              f"{stats.dropped} dropped, {stats.corrupted} corrupted, {stats.delayed} delayed, "
              f"{stats.disconnects} disconnects", file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run the emulator alone (``python -m hoapstack.commands.emulate --link PATH``).

    Child processes use this entry so that they need nothing else of the CLI.
    """
    parser = argparse.ArgumentParser(prog="hoapstack")
    register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["emulate", *(sys.argv[1:] if argv is None else argv)])
    try:
        return run(args)
    except HoapError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
