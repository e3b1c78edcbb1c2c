"""``hoapstack results``: every figure of docs/results.md from the shipped runs, beside the paper.

Example::

    hoapstack results                      # every folder under results/ (seconds)
    hoapstack results results/paper --json
    hoapstack results results/paper --figures out/   # Fig. 5 and Fig. 8 as PNG files

A results folder is what ``hoapstack sweep --out SWEEP --export results/NAME`` wrote
(:mod:`hoapstack.cluster.results`). Each condition's row: runs complete of started, episodes
done of planned, beta (the measured-ZMP share), the learned / initial momentum ratio from the
centre start and over +-10 mm starts (mean +- std [95 % interval]), the plateau episode, the
CoM's forward position and speed at the impact, runs whose CoM moved back first, and the
evaluation and training fall rates.
"""

from __future__ import annotations

import sys
from pathlib import Path

from hoapstack.commands.common import print_json

DEFAULT = Path("results")


def register(sub) -> None:
    p = sub.add_parser("results", help="every figure of docs/results.md from the shipped runs",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("folders", nargs="*", type=Path,
                   help="results folders (default: every folder under results/ with an "
                        "index.json)")
    p.add_argument("--json", action="store_true", help="one JSON object")
    p.add_argument("--figures", type=Path, metavar="DIR",
                   help="also write Fig. 5 (learning curves) and Fig. 8 (CoM from several "
                        "starts; simulates the median learned file) as PNG files into DIR")
    p.set_defaults(func=run)


def _folders(args) -> list[Path]:
    from hoapstack.cluster.results import ResultsError

    if args.folders:
        return list(args.folders)
    found = sorted(p.parent for p in DEFAULT.glob("*/index.json"))
    if not found:
        raise ResultsError(f"no results folder under {DEFAULT}/ (run from the checkout, or "
                           "name one)")
    return found


def _cell(value, digits: int = 2) -> str:
    if value is None:
        return "-"
    if hasattr(value, "text"):
        return value.text(digits)
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def _print(folder: Path, rows) -> None:
    from hoapstack.cluster.results import PAPER

    print(f"## {folder}")
    for c in rows:
        print(f"- {c.condition}: {c.complete}/{c.runs} runs complete, {c.episodes} of "
              f"{c.planned} episodes, beta {_cell(c.zmp_feedback)}")
        print(f"    ratio, centre start  {_cell(c.ratio_centre)}   (paper: "
              f"{PAPER['ratio_centre']})")
        print(f"    ratio, +-10 mm       {_cell(c.ratio_spread)}")
        print(f"    plateau episode      {_cell(c.plateau_episode)}   (paper: "
              f"{PAPER['plateau_episode']})")
        print(f"    CoM x at impact [m]  {_cell(c.impact_com_x, 4)}   (paper: "
              f"{PAPER['impact_com_x']})")
        print(f"    CoM v at impact      {_cell(c.impact_com_v, 4)} m/s")
        back = "-" if c.moves_back_first is None else f"{c.moves_back_first} of {c.complete}"
        print(f"    moves back first     {back}   (paper: {PAPER['moves_back_first']})")
        print(f"    falls: evaluation {_cell(c.fall_rate)}, training "
              f"{_cell(c.train_fall_rate, 3)}")


def run(args) -> int:
    from hoapstack.cluster.results import summarise

    out = {}
    for folder in _folders(args):
        rows = summarise(folder)
        out[str(folder)] = [c.as_dict() for c in rows]
        if args.figures is not None:
            from hoapstack.cluster.results_figures import draw

            for path in draw(folder, args.figures / folder.name,
                             progress=lambda text: print(text, file=sys.stderr, flush=True)):
                print(f"wrote {path}", file=sys.stderr)
        if not args.json:
            _print(folder, rows)
    if args.json:
        print_json(out)
    return 0
