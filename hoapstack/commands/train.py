"""``hoapstack train``: learn the CoM policy for the ball punch, then export learned.npz.

Example::

    hoapstack train --backend dart                      # actor-critic, 300 episodes, all cores
    hoapstack train --backend dart --episodes 2000 --seed 1   # the paper's 2000 episodes
    hoapstack train --backend dart --algo cmaes         # the comparator, 500 episodes
    hoapstack train --backend dart --resume learned_run  # continue an interrupted run
    hoapstack train --backend dart --task paper         # the paper's timing and stroke
    hoapstack train --backend dart --zmp-feedback 1     # the pure measured-ZMP law

On DART the runs train on 0.5 ms physics steps (``hoapstack.constants.TRAINING_PHYSICS_DT``:
it passes ``hoapstack bench fidelity`` and is 1.5x faster per core, docs/speed.md) unless
``--physics-dt`` is given (0.0002: the reference, which ``eval``, ``sim`` and ``deploy`` use).

Progress (episode reward and ball momentum, 50-episode means) goes to stderr.
The run folder (default: next to --out, ``<out stem>_run``) gets checkpoint.pkl
and the PNGs: learning_curve, momentum_curve, policy, com_trajectories.
"""

from __future__ import annotations

import os
import sys
from dataclasses import replace
from pathlib import Path

from hoapstack.commands.common import (
    BACKEND_FLAGS,
    UsageError,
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
from hoapstack.learning.presets import DEFAULT_TASK, TASKS
from hoapstack.learning.report import finish, mean_recent, median_run
from hoapstack.learning.train import (
    ALGOS,
    CHECKPOINT,
    DEFAULT_EPISODES,
    PAPER_EPISODES,
    TrainConfig,
    Trainer,
    saved_config,
)

_STEP_NOTE = ("On DART it trains on 0.5 ms physics steps unless --physics-dt is given "
              "(0.0002: the reference, which eval, sim and deploy use).")


def register(sub) -> None:
    p = sub.add_parser("train", help="learn the CoM policy for the ball punch",
                       description=__doc__.split("\n\n")[0] + " " + _STEP_NOTE)
    # the run's settings default to None: --resume refuses them when given (_refuse_settings)
    p.add_argument("--algo", choices=tuple(ALGOS),
                   help="ac: the paper's actor-critic (default); cmaes: CMA-ES")
    p.add_argument("--episodes", type=positive_int,
                   help="episodes (default: 300 for ac, 500 for cmaes; the paper: 2000 for ac)")
    p.add_argument("--seed", type=int, help="seed of everything random (default 0)")
    p.add_argument("--workers", type=positive_int,
                   help="rollout processes (default: the number of cores; on --resume: the "
                        "run's)")
    p.add_argument("--init-spread", type=spread_m,
                   help="each training episode starts with the CoM offset along psi by a "
                        "uniform draw in [-SPREAD, SPREAD] m, so that the policy learns "
                        "feedback (default 0.01)")
    p.add_argument("--task", choices=tuple(TASKS),
                   help="the task preset: its decision window (the RBF grid's t range), punch "
                        f"and ball; paper: the paper's timing and stroke (default {DEFAULT_TASK})")
    add_zmp_feedback_argument(p, "the controller's, 0.25")
    p.add_argument("--out", type=Path, default=Path("learned.npz"), help="learned policy file")
    p.add_argument("--run-dir", type=Path, help="checkpoints and PNGs (default: <out>_run)")
    p.add_argument("--resume", type=Path, metavar="DIR",
                   help="continue the run in DIR with its settings (--episodes: the new total; "
                        "as many as done: just export); options that would change them "
                        "are refused")
    p.add_argument("--runs", type=positive_int,
                   help="independent runs with seeds SEED, SEED+1, ... (Fig. 5 averages them; "
                        "the median run's policy is exported; default 1)")
    p.add_argument("--json", action="store_true", help="print one JSON summary on stdout")
    add_model_error_argument(p, default=None)
    add_executor_arguments(p)
    add_backend_arguments(p)
    p.set_defaults(func=run, backend=None)  # dart for a new run; on --resume, the run's


def _configs(args, run_dir: Path) -> list[tuple[TrainConfig, Path, bool]]:
    """(config, folder, resume) of each run: one folder, or ``seed<S>`` folders for --runs > 1."""
    from hoapstack.learning.task import punch_spec  # the backend and controller: only when run

    if args.resume:
        subdirs = sorted(d for d in run_dir.glob("seed*") if (d / CHECKPOINT).is_file())
        out = []
        for d in subdirs or [run_dir]:
            saved = saved_config(d)
            _refuse_settings(args, d, saved)
            cfg = replace(saved, episodes=args.episodes or saved.episodes,
                          workers=args.workers or saved.workers)
            out.append((cfg, d, True))
        return out
    args.backend = args.backend or "dart"
    algo, task, seed = args.algo or "ac", args.task or DEFAULT_TASK, args.seed or 0
    preset = TASKS[task]
    spread = 0.01 if args.init_spread is None else args.init_spread
    base = TrainConfig(algo=algo, episodes=args.episodes or DEFAULT_EPISODES[algo],
                       seed=seed, workers=args.workers or os.cpu_count() or 1,
                       env=punch_spec(args.backend, backend_options(args),
                                      init_spread=spread,
                                      model_error=args.model_error or "nominal", task=task,
                                      zmp_feedback=args.zmp_feedback),
                       t_range=(preset.t_start, preset.t_end))
    runs = args.runs or 1
    if runs == 1:
        return [(base, run_dir, False)]
    return [(replace(base, seed=seed + k), run_dir / f"seed{seed + k}", False)
            for k in range(runs)]


RUN_SETTINGS = ("algo", "seed", "init_spread", "task", "zmp_feedback", "model_error", "runs")
"""The options that make a run what it is: a resumed run keeps its own."""


def _refuse_settings(args, run_dir: Path, saved: TrainConfig) -> None:
    """On --resume: a run setting given on the command line (or another backend than the
    run's) would be silently ignored; refuse it, naming the option."""
    given = [f"--{name.replace('_', '-')}" for name in RUN_SETTINGS
             if getattr(args, name) is not None]
    given += [flag for dest, flag in getattr(args, BACKEND_FLAGS).items()
              if getattr(args, dest) is not None]
    backend = getattr(saved.env, "backend", None)
    if args.backend is not None and args.backend != backend:
        given.append(f"--backend {args.backend} (the run's: {backend})")
    if given:
        raise UsageError(f"--resume {run_dir} continues that run with its own settings; "
                         f"{', '.join(given)} would change them: drop them, or start a new "
                         "run (--run-dir)")


def _plant_error(env) -> str:
    return str(env.options.get("backend_options", {}).get("plant_error", "nominal"))


def _errors(env) -> str:
    """"model error X, plant error Y" of a training environment."""
    return f"model error {env.options.get('model_error', 'nominal')}, plant error " \
           f"{_plant_error(env)}"


def run(args) -> int:
    run_dir = args.resume or args.run_dir or args.out.with_name(args.out.stem + "_run")
    pool = executor_choice(args).factory()
    trainers = []
    for config, folder, resume in _configs(args, run_dir):
        trainer = Trainer(config, folder, resume=resume)
        c = trainer.config
        print(f"training {c.algo} for {c.episodes} episodes (seed {c.seed}, {c.workers} "
              f"{args.executor} workers, {_errors(c.env)}) in {folder}",
              file=sys.stderr)
        if c.algo == "ac" and c.episodes < PAPER_EPISODES:
            print(f"(the paper trains the actor-critic for {PAPER_EPISODES} episodes: "
                  f"--episodes {PAPER_EPISODES}: about 25 min on 2 idle cores, 0.75 s an "
                  "episode)", file=sys.stderr)
        trainer.train(progress=True, pool=pool)
        trainers.append(trainer)
    # the exported policy: the median run by ball momentum over its last 50 episodes (the
    # best of R runs would flatter the learner; the paper reports means over runs)
    best = median_run(trainers, lambda tr: mean_recent(tr.history.momentum))
    c = best.config
    print("recording the learned policy (on the reference simulation) and writing the "
          "pictures ...", file=sys.stderr)
    from hoapstack.learning.task import evaluation_spec, training_step  # only when run

    summary = finish(args.out, run_dir, best.deterministic_policy(), evaluation_spec(c.env),
                     [tr.history.returns for tr in trainers],
                     [tr.history.momentum for tr in trainers],
                     meta={"algo": c.algo, "seed": c.seed, "episodes": best.done,
                           "runs": len(trainers), "workers": c.workers,
                           "model_error": c.env.options.get("model_error", "nominal"),
                           "plant_error": _plant_error(c.env),
                           "train_physics_dt": training_step(c.env),
                           "train_wall_s": best.history.wall_s}, workers=c.workers, pool=pool)
    summary |= {"episodes": best.done, "runs": len(trainers), "seed": c.seed,
                "exported": "median run by final_momentum_50",
                "train_wall_s": [tr.history.wall_s for tr in trainers],
                "falls_in_training": [int(sum(tr.history.fell)) for tr in trainers],
                "final_momentum_50": [mean_recent(tr.history.momentum) for tr in trainers]}
    if args.json:
        print_json(summary)
    else:
        print(f"{best.done} episodes x {len(trainers)} run(s), "
              f"{sum(summary['train_wall_s']):.0f} s; ball momentum initial "
              f"{summary['momentum_initial']:.4f}, learned {summary['momentum_learned']:.4f} "
              f"kg m/s; wrote {summary['out']} and the PNGs in {run_dir}")
    return 0
