"""``hoapstack train``: learn the CoM policy for the ball punch, then export learned.npz.

Example::

    hoapstack train --backend dart                      # CMA-ES, 500 episodes, all cores
    hoapstack train --backend dart --algo ac --episodes 2000 --seed 1
    hoapstack train --backend dart --resume learned_run  # continue an interrupted run

Progress (episode reward and ball momentum, 50-episode means) goes to stderr.
The run folder (default: next to --out, ``<out stem>_run``) gets checkpoint.pkl
and the PNGs: learning_curve, momentum_curve, policy, com_trajectories.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from hoapstack.commands.common import positive_int, print_json
from hoapstack.learning.report import finish
from hoapstack.learning.rollout import EnvSpec
from hoapstack.learning.train import ALGOS, TrainConfig, Trainer, saved_config

DEFAULT_EPISODES = {"ac": 2000, "cmaes": 500}


def _spread(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not 0.0 <= value <= 0.02:
        raise argparse.ArgumentTypeError(f"must be within [0, 0.02] m, got {text!r}")
    return value


def register(sub) -> None:
    p = sub.add_parser("train", help="learn the CoM policy for the ball punch",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("--backend", choices=("dart",), default="dart",
                   help="simulator to learn in (default: dart)")
    p.add_argument("--algo", choices=ALGOS, default="cmaes",
                   help="ac: the paper's actor-critic; cmaes: CMA-ES (default)")
    p.add_argument("--episodes", type=positive_int,
                   help="episodes (default: 2000 for ac, 500 for cmaes)")
    p.add_argument("--seed", type=int, default=0, help="seed of everything random (default 0)")
    p.add_argument("--workers", type=positive_int,
                   help="rollout processes (default: the number of cores; on --resume: the "
                        "run's)")
    p.add_argument("--model-error", default="nominal",
                   help="simulated model error: nominal, right_hand_mass_x2, body_com_x_plus_1cm")
    p.add_argument("--init-spread", type=_spread, default=0.01,
                   help="each training episode starts with the CoM offset along psi by a "
                        "uniform draw in [-SPREAD, SPREAD] m, so that the policy learns "
                        "feedback (default 0.01)")
    p.add_argument("--out", type=Path, default=Path("learned.npz"), help="learned policy file")
    p.add_argument("--run-dir", type=Path, help="checkpoints and PNGs (default: <out>_run)")
    p.add_argument("--resume", type=Path, metavar="DIR",
                   help="continue the run in DIR with its settings (--episodes: the new total; "
                        "as many as done: just export)")
    p.add_argument("--json", action="store_true", help="print one JSON summary on stdout")
    p.set_defaults(func=run)


def run(args) -> int:
    from hoapstack.hal.perturb import preset
    preset(args.model_error)  # unknown names fail here, with the valid ones listed
    run_dir = args.resume or args.run_dir or args.out.with_name(args.out.stem + "_run")
    from hoapstack.learning.task import TaskConfig  # DART and the controller: only when run

    spread = args.init_spread
    if args.resume:
        saved = saved_config(args.resume)
        config = TrainConfig(**{f: getattr(saved, f) for f in saved.__dataclass_fields__}
                             | {"episodes": args.episodes or saved.episodes,
                                "workers": args.workers or saved.workers})
    else:
        config = TrainConfig(algo=args.algo, episodes=args.episodes or DEFAULT_EPISODES[args.algo],
                             seed=args.seed, workers=args.workers or os.cpu_count() or 1,
                             env=EnvSpec("punch", {"model_error": args.model_error,
                                                   "task": TaskConfig(init_spread=spread)}))
    trainer = Trainer(config, run_dir, resume=args.resume is not None)
    c = trainer.config
    print(f"training {c.algo} for {c.episodes} episodes (seed {c.seed}, {c.workers} workers, "
          f"model error {c.env.options.get('model_error')}) in {run_dir}", file=sys.stderr)
    start = time.perf_counter()
    trainer.train(progress=True)
    wall = time.perf_counter() - start
    policy = trainer.deterministic_policy()
    print("recording the learned policy and writing the pictures ...", file=sys.stderr)
    summary = finish(args.out, run_dir, policy, c.env, [trainer.history.returns],
                     [trainer.history.momentum],
                     meta={"algo": c.algo, "seed": c.seed, "episodes": trainer.done,
                           "workers": c.workers, "model_error": c.env.options.get("model_error"),
                           "train_wall_s": wall}, workers=c.workers)
    summary |= {"episodes": trainer.done, "train_wall_s": wall,
                "falls_in_training": int(sum(trainer.history.fell))}
    if args.json:
        print_json(summary)
    else:
        print(f"{trainer.done} episodes in {wall:.0f} s; ball momentum initial "
              f"{summary['momentum_initial']:.4f}, learned {summary['momentum_learned']:.4f} "
              f"kg m/s; wrote {summary['out']} and the PNGs in {run_dir}")
    return 0
