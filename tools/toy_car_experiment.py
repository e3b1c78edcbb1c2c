"""The paper's hardware experiment (sec. 7, Fig. 9), emulated: the learned CoM trajectory
replayed open loop on the serial robot, punching a toy car.

Usage::

    python tools/toy_car_experiment.py --policy examples/learned.npz --runs 5 --out runs/car

For the initial policy (theta = 0, the CoM held still: ``DIR/initial.npz``, its nominal run
recorded on DART first) and for the learned one, run k of each (the same k, the same robot
and car) is::

    hoapstack emulate --plant dart --plant-error reality_gap --target car \\
        --target-at X,Y,Z --target-radius R --plant-seed SEED_k --report DIR/runs/P-k.json
    hoapstack deploy --backend hoap2 --port PTY --policy FILE --mode com-trajectory \\
        --task punch --yes --deadline 0.2 --ramp 1.0 --no-record --json

The car stands where the learned task's ball stood (its ``ball_position``, the bumper of its
``ball_radius``), moved along x by a start offset drawn uniformly from +-``--offset`` (a car
set down by hand against a mark), and run k's plant noise has seed ``--seed`` + k: runs
differ as a lab's do. The car's speed is the emulator's measurement (its peak speed after
the punch, :mod:`hoapstack.hal.emulator.target_watch`). Prints the initial and learned car
speeds (mean +- std over the runs) and their ratio beside the paper's 0.42 / 0.71 m/s
(1.7x); writes ``DIR/toy_car.json`` and ``DIR/toy_car.png`` (Fig. 9's analogue: the true
CoM x over time from the impact for both policies, and the car speeds). Progress on
stderr. Loopback only (the deploy nodes talk over 127.0.0.1); every emulator and deploy
process is stopped whatever happens (Ctrl-C included).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from hoapstack.hal.emulator.process import EmulatorProcess
from hoapstack.learning.evaluate import save_initial
from hoapstack.learning.export import load_learned

ROOT = Path(__file__).resolve().parents[1]
PAPER = {"initial": 0.42, "learned": 0.71}  # [m/s], sec. 7 / Fig. 9
POLICIES = ("initial", "learned")
DEPLOY_TIMEOUT = 300.0  # [s] wall, one deploy run


def say(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def stop_group(proc: subprocess.Popen) -> None:
    """SIGTERM to the process group (the robot node stops as on a signal: decelerate, hold,
    deactivate), SIGKILL after 10 s."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGTERM)
    try:
        proc.communicate(timeout=10.0)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()


def deploy(port: Path, policy: Path, ramp: float, duration: float | None = None) -> dict:
    """One ``hoapstack deploy`` (both nodes) to its end; the robot node's JSON summary.

    Its own process group, killed whatever happens (the two nodes are its children)."""
    argv = [sys.executable, "-m", "hoapstack.cli", "deploy", "--backend", "hoap2",
            "--port", str(port), "--policy", str(policy), "--mode", "com-trajectory",
            "--task", "punch", "--yes", "--deadline", "0.2", "--ramp", repr(ramp),
            "--no-record", "--json"]
    if duration is not None:
        argv += ["--duration", repr(duration)]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p))
    proc = subprocess.Popen(argv, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=DEPLOY_TIMEOUT)
    finally:
        if proc.poll() is None:  # a timeout, an error or Ctrl-C here: no node is left behind
            stop_group(proc)
    lines = [ln for ln in out.splitlines() if ln.startswith("{")]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f"deploy exited {proc.returncode}: {err[-1500:]}")
    return json.loads(lines[-1])


def one_run(policy: Path, report: Path, at: tuple[float, float, float], radius: float,
            seed: int, plant_error: str, ramp: float, duration: float | None = None) -> dict:
    """Emulator with the car, one deploy against it, the emulator stopped: what was measured
    (the emulator's report) with the deploy's ``fell`` and ``ended_held``."""
    with tempfile.TemporaryDirectory(prefix="toy-car-") as tmp:
        extra = ["--plant-error", plant_error, "--target", "car",
                 "--target-at", ",".join(repr(v) for v in at), "--target-radius", repr(radius),
                 "--plant-seed", str(seed), "--report", str(report)]
        with EmulatorProcess(Path(tmp) / "hoap2", plant="dart", extra=extra) as emu:
            result = deploy(emu.link, policy, ramp, duration)
        # the emulator writes its report as it stops (the with block's end)
    measured = json.loads(report.read_text())
    robot = {k: result.get(k) for k in ("fell", "ended_held", "rate_fraction", "ticks",
                                        "commands_received", "stale_events")}
    return measured | {"deploy": robot}


def stats(speeds: list[float]) -> dict:
    a = np.asarray(speeds, dtype=float)
    return {"speeds": a.tolist(), "mean": float(a.mean()), "std": float(a.std())}


def plot(path: Path, runs: dict[str, list[dict]], plant_error: str) -> None:
    """Fig. 9's analogue: CoM x from the impact, and the car speeds per run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4), gridspec_kw={"width_ratios": [2, 1]})
    colours = {"initial": "tab:blue", "learned": "tab:red"}
    for name, rs in runs.items():
        hits = [r["t_contact"] for r in rs if r["t_contact"] is not None]
        planned = float(np.median(hits)) if hits else 0.0  # a miss: the others' impact
        for k, r in enumerate(rs):
            tr = r["trace"]
            t = np.asarray(tr["t"]) - (r["t_contact"] if r["t_contact"] is not None
                                       else planned)
            x = (np.asarray(tr["com_x"]) - tr["com_x"][0]) * 1e3
            ax.plot(t, x, color=colours[name], lw=1.2 if k == 0 else 0.6,
                    alpha=1.0 if k == 0 else 0.5,
                    label=f"{name} policy" if k == 0 else None)
    ax.axvline(0.0, color="k", lw=0.8, ls=":")
    ax.set_xlim(-2.0, 1.0)
    ax.set_xlabel("time from the impact [s]")
    ax.set_ylabel("true CoM x from its start [mm]")
    ax.set_title(f"CoM x, open-loop replay on the emulated robot ({plant_error})")
    ax.legend()
    for i, name in enumerate(POLICIES):
        v = [r["speed"] for r in runs[name]]
        bx.scatter(np.full(len(v), i) + np.linspace(-0.1, 0.1, len(v)), v, color=colours[name])
        bx.errorbar(i + 0.25, np.mean(v), yerr=np.std(v), fmt="o", color=colours[name],
                    capsize=4)
        bx.hlines(PAPER[name], i - 0.3, i + 0.3, color="k", ls="--", lw=0.8)
    bx.set_xticks(range(len(POLICIES)), POLICIES)
    bx.set_xlim(-0.5, len(POLICIES) - 0.5)
    bx.set_ylabel("car speed [m/s]")
    bx.set_title("car speed per run (dashed: the paper's)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--policy", type=Path, required=True, help="the learned.npz")
    p.add_argument("--runs", type=int, default=5, help="runs per policy (default 5)")
    p.add_argument("--out", type=Path, required=True, help="folder for the results")
    p.add_argument("--plant-error", default="reality_gap", help="default reality_gap")
    p.add_argument("--offset", type=float, default=0.005,
                   help="car start offsets along x, uniform in +-this [m] (default 0.005)")
    p.add_argument("--seed", type=int, default=0, help="first plant-noise seed, offsets' seed")
    p.add_argument("--ramp", type=float, default=1.0, help="deploy start-up ramp [s]")
    args = p.parse_args()
    if args.runs < 1 or not args.offset >= 0:
        p.error("--runs must be >= 1 and --offset >= 0")
    learned = load_learned(args.policy)
    out = args.out
    (out / "runs").mkdir(parents=True, exist_ok=True)
    say(f"toy car: the initial policy of {args.policy} (its nominal run on DART) ...")
    files = {"initial": save_initial(args.policy, out / "initial.npz"),
             "learned": args.policy}
    ball = np.asarray(learned.task["ball_position"], dtype=float)
    radius = float(learned.task["task"]["ball_radius"])
    offsets = np.random.default_rng(args.seed).uniform(-args.offset, args.offset, args.runs)
    runs: dict[str, list[dict]] = {name: [] for name in POLICIES}
    t0 = time.monotonic()
    for k in range(args.runs):
        at = (float(ball[0] + offsets[k]), float(ball[1]), float(ball[2]))
        for name in POLICIES:
            say(f"run {k + 1}/{args.runs} {name}: car at x {at[0]:+.4f} m (offset "
                f"{offsets[k] * 1e3:+.1f} mm), plant seed {args.seed + k} "
                f"({time.monotonic() - t0:.0f} s) ...")
            r = one_run(files[name], out / "runs" / f"{name}-{k}.json", at, radius,
                        args.seed + k, args.plant_error, args.ramp)
            say(f"  car speed {r['speed']:.3f} m/s, fell {r['deploy']['fell']}")
            runs[name].append(r | {"offset": float(offsets[k]), "seed": args.seed + k})
    summary = {name: stats([r["speed"] for r in runs[name]]) for name in POLICIES}
    ratio = summary["learned"]["mean"] / summary["initial"]["mean"] \
        if summary["initial"]["mean"] > 0 else math.inf
    result = {"policy": str(args.policy), "plant_error": args.plant_error, "runs": args.runs,
              "offset": args.offset, "seed": args.seed, "car_speed": summary, "ratio": ratio,
              "paper": PAPER | {"ratio": PAPER["learned"] / PAPER["initial"]},
              "fell": {n: sum(bool(r["deploy"]["fell"]) for r in runs[n]) for n in POLICIES},
              "per_run": {n: [{k: v for k, v in r.items() if k != "trace"} for r in runs[n]]
                          for n in POLICIES}}
    (out / "toy_car.json").write_text(json.dumps(result, indent=1))
    plot(out / "toy_car.png", runs, args.plant_error)
    print(f"toy car ({args.runs} runs each, plant {args.plant_error}):")
    for name in POLICIES:
        s = summary[name]
        print(f"  {name:8s} car speed {s['mean']:.3f} +- {s['std']:.3f} m/s   "
              f"(paper {PAPER[name]:.2f} m/s)")
    print(f"  ratio    {ratio:.2f}x                    (paper "
          f"{PAPER['learned'] / PAPER['initial']:.1f}x)")
    print(f"  falls: initial {result['fell']['initial']}, learned {result['fell']['learned']}; "
          f"wrote {out / 'toy_car.json'}, {out / 'toy_car.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
