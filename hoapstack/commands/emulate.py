"""``hoapstack emulate``: a HOAP-2 device emulator on a pseudo-terminal.

Example::

    hoapstack emulate --link /tmp/hoap2 --plant dart &
    hoapstack sim --backend hoap2 --port /tmp/hoap2 --controller wholebody --duration 5 --json
    kill %1      # SIGINT or SIGTERM: stops cleanly and removes /tmp/hoap2

The emulator speaks the wire protocol of ``docs/protocol.md`` on a pty whose
slave side is symlinked at ``--link``; any command taking ``--backend hoap2
--port PATH`` runs against it. It prints ``ready LINK -> PTY`` on stderr once
the link exists, and a summary when it stops (``--json``: one JSON object).
The emulator itself is :mod:`hoapstack.hal.emulator` (also runnable as
``python -m hoapstack.hal.emulator``); this command parses and prints.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

from hoapstack.commands.common import print_json
from hoapstack.hal.emulator.assembly import describe, serve
from hoapstack.hal.emulator.options import add_arguments, config_from_args


def register(sub) -> None:
    p = sub.add_parser("emulate", help="HOAP-2 device emulator on a pseudo-terminal",
                       description="Serve the HOAP-2 wire protocol on a pty symlinked at "
                                   "--link, with a DART or kinematic plant behind it.")
    add_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    stats = serve(config_from_args(args), args.max_seconds)
    if args.json:
        print_json(dataclasses.asdict(stats))
    else:
        print(describe(stats), file=sys.stderr)
    return 0
