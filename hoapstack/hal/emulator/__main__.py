"""Run the emulator alone: ``python -m hoapstack.hal.emulator --link PATH [--plant dart]``.

The same options and output as ``hoapstack emulate``, without the rest of the
command line: :class:`~hoapstack.hal.emulator.process.EmulatorProcess` starts
this in its child.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys

from hoapstack.exceptions import HoapError
from hoapstack.hal.emulator.assembly import describe, serve
from hoapstack.hal.emulator.options import add_arguments, config_from_args


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv`` (default: the process's), serve, print the summary; the exit code."""
    parser = argparse.ArgumentParser(prog="python -m hoapstack.hal.emulator",
                                     description="A HOAP-2 device emulator on a pseudo-terminal.")
    add_arguments(parser)
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        stats = serve(config_from_args(args), args.max_seconds)
    except HoapError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(dataclasses.asdict(stats)))
    else:
        print(describe(stats), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
