"""``hoapstack robustness``: a learned policy under every plant-error preset.

Example::

    hoapstack robustness --policy examples/learned.npz --runs 5
    hoapstack robustness --policy learned.npz --plant-errors body_com_x_plus_1cm,reality_gap --json

Per preset: the learned policy's fall rate and the momentum ratio learned / initial, as a
table on stdout (or ``--json``: ``presets`` maps each preset to its ``fell_rate`` and
``ratio`` among other figures) and a PNG (``--png``, default beside the policy).
"""

from __future__ import annotations

import sys
from pathlib import Path

from hoapstack.commands.common import (
    add_model_error_argument,
    positive_int,
    print_json,
    spread_m,
)


def _names(text: str) -> list[str]:
    return [n.strip() for n in text.split(",") if n.strip()]


def register(sub) -> None:
    p = sub.add_parser("robustness", help="a learned policy under every plant-error preset",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("--policy", type=Path, required=True, help="learned.npz")
    p.add_argument("--plant-errors", type=_names, default=[], metavar="A,B,...",
                   help="presets of hoapstack.hal.plant_errors (default: all)")
    p.add_argument("--runs", type=positive_int, default=5, help="runs per preset (default 5)")
    p.add_argument("--spread", type=spread_m, default=0.01,
                   help="initial CoM offset range along psi [m] (default 0.01)")
    p.add_argument("--workers", type=positive_int, default=1, help="rollout processes")
    p.add_argument("--png", type=Path, help="the figure (default <policy>_robustness.png)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_model_error_argument(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from tqdm import tqdm

    from hoapstack.robustness.figure import figure, table
    from hoapstack.robustness.study import check_presets, robustness

    presets = check_presets(args.plant_errors)
    with tqdm(total=len(presets), unit="preset", file=sys.stderr, leave=False,
              desc="robustness") as bar:
        def progress(name: str) -> None:
            bar.set_postfix_str(name)
            bar.update(1)

        study = robustness(args.policy, presets, args.runs, args.spread, args.workers,
                           model_error=args.model_error, progress=progress)
    png = args.png or args.policy.with_name(args.policy.stem + "_robustness.png")
    study["png"] = str(figure(study, png))
    if args.json:
        print_json(study)
        return 0
    print(table(study))
    print(f"figure: {study['png']}")
    return 0
