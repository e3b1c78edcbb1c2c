"""``hoapstack bench``: speed measurements, one sub-benchmark per module.

Example::

    hoapstack bench sim --json

Each module in :data:`BENCHES` provides ``register(sub)``, which adds its
parser under ``hoapstack bench`` and sets ``func(args) -> int``; adding a
benchmark is one line here. Benchmarks print figures; tests never assert
them.
"""

from __future__ import annotations

import importlib

BENCHES = (
    "hoapstack.bench.sim",
    "hoapstack.bench.serial",
    "hoapstack.bench.controller",
)


def register(sub) -> None:
    p = sub.add_parser("bench", help="speed benchmarks (bench sim, ...)",
                       description="Speed benchmarks; each prints its figures (--json: one "
                                   "JSON object).")
    inner = p.add_subparsers(dest="bench", metavar="BENCH", parser_class=type(p))
    for name in BENCHES:
        importlib.import_module(name).register(inner)
    p.set_defaults(func=lambda args: _missing(p))


def _missing(parser) -> int:
    parser.print_help()
    return 2
