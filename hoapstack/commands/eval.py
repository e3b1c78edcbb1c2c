"""``hoapstack eval``: ball momentum of the initial and of a learned CoM policy.

Example::

    hoapstack eval --policy examples/learned.npz --backend dart --runs 5 --json
    hoapstack eval --policy learned.npz --model-error body_com_x_plus_1cm

Both policies run deterministically (their mean); runs differ by the initial CoM,
offset along the psi line by a seeded uniform draw in [-spread, spread].
"""

from __future__ import annotations

import sys
from pathlib import Path

from hoapstack.commands.common import positive_int, print_json, spread_m
from hoapstack.learning.evaluate import evaluate
from hoapstack.learning.export import MalformedLearnedFile, load_learned
from hoapstack.learning.rollout import EnvSpec


def register(sub) -> None:
    p = sub.add_parser("eval", help="ball momentum of the initial and a learned policy",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("--policy", type=Path, required=True, help="learned.npz")
    p.add_argument("--backend", choices=("dart",), default="dart", help="simulator (dart)")
    p.add_argument("--runs", type=positive_int, default=5, help="runs per policy (default 5)")
    p.add_argument("--model-error", default="nominal",
                   help="simulated model error: nominal, right_hand_mass_x2, body_com_x_plus_1cm")
    p.add_argument("--spread", type=spread_m, default=0.003,
                   help="initial CoM offset range along psi [m] (default 0.003)")
    p.add_argument("--workers", type=positive_int, default=1, help="rollout processes")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args) -> int:
    from hoapstack.hal.dart.plant_errors import preset
    preset(args.model_error)
    learned = load_learned(args.policy)
    from hoapstack.learning.task import env_options  # DART and the controller: only when run

    try:
        options = env_options(learned.task, args.model_error)
    except (KeyError, TypeError) as err:
        raise MalformedLearnedFile(args.policy, f"task_json does not describe a punching "
                                                f"task ({type(err).__name__}: {err})") from err
    spec = EnvSpec("punch", options)
    print(f"evaluating {args.policy} ({args.runs} runs each, model error {args.model_error})",
          file=sys.stderr)
    result = evaluate(learned.policy(), spec, args.runs, args.spread, args.workers).as_dict()
    result |= {"policy": str(args.policy), "model_error": args.model_error}
    if args.json:
        print_json(result)
        return 0
    print(f"ball momentum [kg m/s] over {result['runs']} runs:")
    print(f"  initial (CoM held still): {result['momentum_initial']:.4f} "
          f"+- {result['momentum_initial_std']:.4f}")
    print(f"  learned (deterministic):  {result['momentum_learned']:.4f} "
          f"+- {result['momentum_learned_std']:.4f}  ({result['ratio']:.2f}x)")
    print(f"  fall rate: learned {result['fell_rate']:.2f}, "
          f"initial {result['fell_rate_initial']:.2f}")
    return 0
