"""``hoapstack sweep``: train every combination of learners, seeds, model errors, tasks, ...

Example::

    hoapstack sweep --algos ac,cmaes --seeds 0-4 --model-errors none,tip_mass_x2 \\
        --episodes 2000 --out sweeps/paper
    hoapstack sweep sweep.toml --executor ray --ray-address auto

A sweep file (TOML) holds ``[axes]`` (algos, seeds, model_errors, plant_errors, tasks,
ball_placements, episodes; seeds as a list or a range "0-4") and ``[settings]`` (workers,
eval_runs, init_spread, cma_popsize, backend, checkpoint_every, zmp_feedback, physics_dt),
optionally ``out``; flags override it. One folder per run under OUT/runs; run the same
command again to resume (complete runs are skipped, an interrupted one continues from its
checkpoint). Start the same command more than once (on one host or on hosts sharing OUT)
and the processes share the runs. At the end: OUT/results.json, OUT/results.md (mean +- std
over seeds per condition) and OUT/momentum_curve.png, OUT/learning_curve.png (Fig. 5, a std
band per condition).

``hoapstack sweep --out OUT --export DEST [--export-learned]`` runs nothing: it writes what
OUT has finished so far (per-episode return, momentum and fall flag of every run, complete
or not; the evaluations of complete runs) compactly into DEST, to commit
(:mod:`hoapstack.cluster.sweep_export`); it may run while the sweep does.
"""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

from hoapstack.cluster.sweep import Settings, Sweep, SweepError, replace_settings
from hoapstack.cluster.sweep_run import run_sweep
from hoapstack.commands.common import (
    add_executor_arguments,
    add_zmp_feedback_argument,
    executor_choice,
    positive_float,
    positive_int,
    print_json,
)

FLAG_AXES = ("algos", "seeds", "model_errors", "plant_errors", "tasks", "ball_placements",
             "episodes")
FILE_KEYS = ("axes", "settings", "out")


def register(sub) -> None:
    p = sub.add_parser("sweep", help="train over a grid of settings; mean +- std per condition",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("file", nargs="?", type=Path, help="sweep file (TOML)")
    for axis in FLAG_AXES:
        p.add_argument("--" + axis.replace("_", "-"), dest=axis, metavar="LIST",
                       help=f"the {axis.replace('_', ' ')} axis, comma-separated"
                            + (" or a range such as 0-4" if axis == "seeds" else ""))
    p.add_argument("--workers", type=positive_int, help="rollout workers per run (default 2)")
    p.add_argument("--eval-runs", type=positive_int,
                   help="evaluation runs per learned policy (default 5)")
    p.add_argument("--cma-popsize", type=positive_int,
                   help="CMA-ES population (default 17)")
    add_zmp_feedback_argument(p, "the controller's, 0.25")
    p.add_argument("--physics-dt", type=positive_float, metavar="S",
                   help="the DART physics step the runs train on [s] (default 0.0005, the "
                        "training step; 0.0002: the reference, as sweeps before this option)")
    p.add_argument("--out", type=Path, help="sweep folder (default: sweep_out)")
    p.add_argument("--json", action="store_true", help="print the per-condition results as JSON")
    p.add_argument("--export", type=Path, metavar="DEST",
                   help="train nothing: write what the sweep in --out finished so far "
                        "(per-episode return, momentum, fall flag) compactly into DEST")
    p.add_argument("--export-learned", action="store_true",
                   help="with --export: also copy each condition's median complete run's "
                        "learned file")
    add_executor_arguments(p)
    p.set_defaults(func=run)


def _read_file(path: Path) -> dict:
    try:
        data = tomllib.loads(path.read_text())
    except OSError as err:
        raise SweepError(f"{path}: cannot read the sweep file ({err.strerror})") from None
    except tomllib.TOMLDecodeError as err:
        raise SweepError(f"{path}: not TOML ({err})") from None
    for key in data:
        if key not in FILE_KEYS:
            raise SweepError(f"{path}: unknown key {key!r}; valid: {', '.join(FILE_KEYS)}")
    return data


def make_sweep(args) -> tuple[Sweep, Path]:
    """The checked sweep of the file and flags, and its folder."""
    data = _read_file(args.file) if args.file else {}
    axes = dict(data.get("axes", {}))
    for axis in FLAG_AXES:
        if getattr(args, axis) is not None:
            axes[axis] = getattr(args, axis)
    if not axes:
        raise SweepError("a sweep needs at least one axis (a file or flags such as --seeds 0-4)")
    file_settings = data.get("settings", {})
    settings = replace_settings(Settings(), **file_settings)
    settings = replace_settings(settings, workers=args.workers, eval_runs=args.eval_runs,
                                cma_popsize=args.cma_popsize, zmp_feedback=args.zmp_feedback,
                                physics_dt=args.physics_dt)
    out = args.out or Path(data.get("out", "sweep_out"))
    return Sweep.make(axes, settings), out


def export(args) -> int:
    """``--export``: the compact results of the folder ``--out`` (its own sweep.json)."""
    from hoapstack.cluster.sweep_export import export as write_export

    if args.out is None:
        raise SweepError("--export needs --out, the sweep folder to export")
    index = write_export(args.out, args.export, learned=args.export_learned,
                         progress=lambda text: print(text, file=sys.stderr, flush=True))
    runs = index["runs"]
    done = sum(e["episodes"] for e in runs)
    complete = sum(e["complete"] for e in runs)
    if args.json:
        print_json(index)
    else:
        print(f"exported {len(runs)} of {index['points']} run(s) of {args.out} to "
              f"{args.export}: {complete} complete, {done} of {index['planned']} episodes "
              f"({100 * done / index['planned']:.1f} %)")
    return 0


def run(args) -> int:
    if args.export is not None:
        return export(args)
    if args.export_learned:
        raise SweepError("--export-learned needs --export DEST")
    sweep, out = make_sweep(args)            # every point checked before any runs
    pool = executor_choice(args).factory()   # the cluster reached before anything is written
    n = len(sweep.points())
    print(f"sweep of {n} runs ({', '.join(f'{a}: {len(v)}' for a, v in sweep.axes.items())}) "
          f"in {out}, {args.executor} executor", file=sys.stderr)
    summary = run_sweep(sweep, out, pool)
    assert summary is not None
    if "pending" in summary:  # runs of another process on the same folder: its report
        if args.json:
            print_json({"out": str(out), "pending": summary["pending"]})
        return 0
    if args.json:
        print_json({"out": str(out), "conditions": summary["conditions"]})
    else:
        print((out / "results.md").read_text(), end="")
        print(f"wrote {out}/results.json, results.md, momentum_curve.png, learning_curve.png")
    return 0
