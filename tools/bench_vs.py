"""One ``hoapstack bench`` command on this tree and on an earlier revision, back to back.

Usage::

    python tools/bench_vs.py 2b8d986 sim --seconds 2
    python tools/bench_vs.py 2b8d986 controller --rounds 5
    python tools/bench_vs.py 84d0981 sim --key breakdown_us_per_tick.sole_sensors

The revision is unpacked once (``hoapstack.bench.baseline.source_tree``: ``git archive``
into a cache folder; a folder holding ``hoapstack/`` is taken as is). Each round runs
``python -m hoapstack.cli bench <BENCH> ... --json`` first on this tree, then on the
baseline, each in a fresh process of this interpreter with its tree first on
``PYTHONPATH``, so the machine's load falls on both alike. It prints, per figure, the
median (min - max) over the rounds of each side and the ratio of the medians, this over
baseline. A figure the baseline's benchmark does not print shows as "-".

Default figures: sim: tick_us, dart_step_us, real_time_factor,
real_time_factor_with_controller; controller: tick_us_p50, tick_us_p99, replay_us_p50,
replay_us_p99. ``--key`` (repeatable, dotted for nested keys) chooses others.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

from hoapstack.bench.baseline import HERE, BaselineError, run_in_tree, source_tree

DEFAULT_KEYS = {
    "sim": ["tick_us", "dart_step_us", "real_time_factor", "real_time_factor_with_controller"],
    "controller": ["tick_us_p50", "tick_us_p99", "replay_us_p50", "replay_us_p99"],
}


def run_bench(tree: Path, bench_args: list[str]) -> dict:
    """``hoapstack bench ... --json`` of ``tree`` in a fresh process; its JSON object."""
    return run_in_tree(tree, ["-m", "hoapstack.cli", "bench", *bench_args, "--json"],
                       f"bench {' '.join(bench_args)}")


def figure(out: dict, key: str) -> float:
    """A dotted key's number in a benchmark's JSON (nan when it does not print it)."""
    value: object = out
    for part in key.split("."):
        if not isinstance(value, dict) or part not in value:
            return float("nan")
        value = value[part]
    return float(value) if isinstance(value, (int, float)) else float("nan")


def summary(values: list[float]) -> str:
    a = np.array(values)
    if not np.isfinite(a).any():
        return "-"
    return f"{np.nanmedian(a):.3g} ({np.nanmin(a):.3g}-{np.nanmax(a):.3g})"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("baseline", help="git revision (or source folder) to compare with")
    p.add_argument("bench", help="the benchmark: sim, controller, ...")
    p.add_argument("--rounds", type=int, default=3, help="alternating rounds (default 3)")
    p.add_argument("--key", action="append", default=None, help="figure to show (dotted)")
    args, bench_args = p.parse_known_args(argv)
    if args.rounds < 1:
        p.error("--rounds must be >= 1")
    try:
        base = source_tree(args.baseline)
    except BaselineError as err:
        p.exit(2, f"bench_vs: {err}\n")
    keys = args.key or DEFAULT_KEYS.get(args.bench, [])
    if not keys:
        p.error(f"no default figures for bench {args.bench!r}: name them with --key")
    runs: dict[str, list[dict]] = {"this": [], "baseline": []}
    for k in range(args.rounds):
        for name, tree in (("this", HERE), ("baseline", base)):
            print(f"round {k + 1}/{args.rounds}: {name}", file=sys.stderr, flush=True)
            runs[name].append(run_bench(tree, [args.bench, *bench_args]))
    print(f"bench {args.bench} {' '.join(bench_args)}: this tree vs {args.baseline} "
          f"({base}), {args.rounds} rounds, median (min-max); load {os.getloadavg()[0]:.2f}")
    for key in keys:
        this = [figure(o, key) for o in runs["this"]]
        then = [figure(o, key) for o in runs["baseline"]]
        ratio = np.nanmedian(this) / np.nanmedian(then) if np.isfinite(then).any() else np.nan
        print(f"  {key:40s} this {summary(this):26s} baseline {summary(then):26s} "
              f"ratio {ratio:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
