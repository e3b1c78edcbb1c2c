"""``hoapstack eval``: ball momentum of the initial and of a learned CoM policy.

Example::

    hoapstack eval --policy examples/learned.npz --backend dart --runs 5 --json
    hoapstack eval --policy learned.npz --model-error body_com_x_plus_1cm
    hoapstack eval --policy learned.npz --plant-error body_com_x_plus_1cm
    hoapstack eval --policy learned.npz --zmp-feedback 1   # the pure measured-ZMP law

Both policies run deterministically (their mean); runs differ by the initial CoM,
offset along the psi line by a seeded uniform draw in [-spread, spread].
"""

from __future__ import annotations

import sys
from pathlib import Path

from hoapstack.commands.common import (
    add_backend_arguments,
    add_executor_arguments,
    add_model_error_argument,
    add_zmp_feedback_argument,
    backend_options,
    executor_choice,
    positive_int,
    print_json,
    spread_m,
)
from hoapstack.learning.evaluate import evaluate, learned_task


def register(sub) -> None:
    p = sub.add_parser("eval", help="ball momentum of the initial and a learned policy",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("--policy", type=Path, required=True, help="learned.npz")
    p.add_argument("--runs", type=positive_int, default=5, help="runs per policy (default 5)")
    p.add_argument("--spread", type=spread_m, default=0.01,
                   help="initial CoM offset range along psi [m] (default 0.01: the training "
                        "spread)")
    p.add_argument("--workers", type=positive_int, default=1, help="rollout processes")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--record", type=Path, metavar="DIR",
                   help="also record the learned policy's episodes to DIR/learned-<k>.mcap "
                        "(run again in this process: the same episodes)")
    add_model_error_argument(p)
    add_zmp_feedback_argument(p, "the learned file's")
    add_executor_arguments(p)
    add_backend_arguments(p)
    p.set_defaults(func=run)


def zmp_feedback(spec) -> float:
    """The controller's measured-ZMP share beta the task runs with."""
    from hoapstack.wholebody.controller import ControllerConfig

    return spec.options.get("controller", ControllerConfig()).zmp_feedback


def run(args) -> int:
    options = backend_options(args)
    pool = executor_choice(args).factory()
    plant_error = options.get("plant_error", "nominal")
    policy, spec = learned_task(args.policy, args.backend, options, args.model_error,
                                args.zmp_feedback)
    beta = zmp_feedback(spec)
    print(f"evaluating {args.policy} ({args.runs} runs each, model error {args.model_error}, "
          f"plant error {plant_error}, zmp feedback {beta})", file=sys.stderr)
    result = evaluate(policy, spec, args.runs, args.spread, args.workers,
                      pool=pool).as_dict()
    result |= {"policy": str(args.policy), "model_error": args.model_error,
               "plant_error": plant_error, "zmp_feedback": beta}
    if args.record is not None:
        from hoapstack.deploy.record.episodes import record_episodes

        result["recordings"] = record_episodes(args.record, policy, spec, args.runs,
                                               args.spread, policy_file=args.policy)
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
