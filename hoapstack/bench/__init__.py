"""Speed measurements behind ``hoapstack bench ...``: figures are printed, never asserted.

Each module is a library: a function that measures and returns the figures
(``sim.measure``, ``serial.bench_serial``, ``controller.measure``) and
``format_report`` that turns them into text; the command line
(:mod:`hoapstack.commands.bench`) parses the options and prints.
"""

from __future__ import annotations

from typing import Protocol


class Progress(Protocol):
    """What a benchmark reports its progress to (a ``tqdm`` bar fits)."""

    def update(self, n: int = 1) -> object: ...
