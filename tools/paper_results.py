"""The figures of docs/results.md from the sweep folders that made them.

    python tools/paper_results.py --main runs/main --placement runs/placement \
        [--paper runs/paper] --out docs/figures [--export examples/learned.npz] \
        [--zmp-feedback 1.0[,0.01]] [--reference-eval]

Prints the Markdown rows (5-run mean +- std of each figure, the 95 % interval of the mean) and
writes: fig5_momentum.png (the paper's Fig. 5: per condition the mean over runs of the
50-episode moving average of the ball momentum, band +- 1 std), placement.png (the ratio
learned / initial against where the ball stands), and the median nominal run's policy.png
(Fig. 6) as fig6_policy.png. ``--export FILE`` writes the median nominal run's policy as FILE
with FILE's run folder as ``train --runs 5`` makes them (Fig. 5 over the 5 runs, Fig. 6, and
Fig. 8 from five starts): the shipped examples/learned.npz. ``--zmp-feedback BETA[,K]``
evaluates every run of the main sweep again (5 runs from +-10 mm starts, its own model error)
with the controller's measured-ZMP share set to BETA (1.0: the pure measured-ZMP law) and,
if given, the ZMP compensation's gain to K (default 0.05; at beta 1 that gain rocks the
robot at 8 Hz, docs/learning.md). ``--reference-eval`` evaluates them again on the 0.2 ms
reference step (for runs trained on the 0.5 ms training step, whose sweep evaluated them
on that step).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hoapstack.learning.plots import condition_curves, moving_average  # noqa: E402

T_95_4DOF = 2.776
FIGURES = ("momentum_initial", "momentum_learned", "ratio", "fell_rate", "train_fall_rate")
EVAL_SPREAD = 0.01  # as the sweep's evaluation
MISSED = 1e-4  # kg m/s: an initial momentum below this is a fist that missed the ball


def load(folder: Path) -> dict[str, list[dict]]:
    """The runs of a sweep folder by condition (each: its result.json)."""
    by: dict[str, list[dict]] = {}
    for f in sorted((folder / "runs").glob("*/result.json")):
        r = json.loads(f.read_text())
        r["folder"] = f.parent
        by.setdefault(r["condition"], []).append(r)
    return by


def stats(values) -> dict:
    """Mean, std (over runs, ddof 0 as the sweep tables) and the 95 % interval of the mean."""
    v = np.array([np.nan if x is None else x for x in values], dtype=float)
    v = v[np.isfinite(v)]
    if len(v) == 0:
        return {"n": 0, "mean": float("nan"), "std": float("nan"), "lo": float("nan")}
    half = T_95_4DOF * v.std(ddof=1) / np.sqrt(len(v)) if len(v) > 1 else float("nan")
    return {"n": len(v), "mean": float(v.mean()), "std": float(v.std()),
            "lo": float(v.mean() - half), "hi": float(v.mean() + half)}


def plateau(runs: list[dict], fraction: float = 0.9, window: int = 50) -> int:
    """First episode at which the mean over runs of the moving average reaches ``fraction``
    of its final value."""
    n = min(len(r["momentum"]) for r in runs)
    mean = np.mean([moving_average(r["momentum"][:n], window) for r in runs], axis=0)
    return int(np.argmax(mean >= fraction * mean[-1])) + 1


def row(condition: str, runs: list[dict]) -> dict:
    out = {"condition": condition, "runs": len(runs),
           "episodes": runs[0]["episodes"], "plateau_episode": plateau(runs)}
    for key in FIGURES:
        out[key] = stats([r["figures"][key] for r in runs])
    if out["momentum_initial"]["mean"] < MISSED:  # the still robot misses: no ratio
        out["ratio"] = stats([])
    out["train_return_50"] = stats([np.mean(r["returns"][-50:]) for r in runs])
    return out


def fmt(s: dict, digits: int = 4) -> str:
    return f"{s['mean']:.{digits}f} +- {s['std']:.{digits}f}"


def print_rows(rows: list[dict]) -> None:
    print("| condition | runs | episodes | initial [kg m/s] | learned [kg m/s] | ratio "
          "(95 % interval) | eval falls | training falls | plateau [episode] | reward, last 50 |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        ratio = r["ratio"]
        interval = f"{fmt(ratio, 2)} ({ratio['lo']:.2f}-{ratio['hi']:.2f})" if ratio["n"] \
            else "- (initial 0)"
        print(f"| {r['condition']} | {r['runs']} | {r['episodes']} | "
              f"{fmt(r['momentum_initial'])} | {fmt(r['momentum_learned'])} | {interval} | "
              f"{r['fell_rate']['mean']:.2f} | {r['train_fall_rate']['mean']:.2f} | "
              f"{r['plateau_episode']} | {fmt(r['train_return_50'], 2)} |")


def median_run(runs: list[dict]) -> dict:
    """As ``train --runs``: the median by the last 50 training episodes' momentum."""
    ranked = sorted(runs, key=lambda r: r["figures"]["train_momentum_50"])
    return ranked[(len(ranked) - 1) // 2]


def placement_figure(path: Path, by: dict[str, list[dict]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    xs, ratio, init, learned = [], [], [], []
    for runs in by.values():
        xs.append(runs[0]["point"]["ball"])
        ratio.append(stats([r["figures"]["ratio"] for r in runs]))
        init.append(stats([r["figures"]["momentum_initial"] for r in runs]))
        learned.append(stats([r["figures"]["momentum_learned"] for r in runs]))
    order = np.argsort(xs)
    x = np.array(xs)[order]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.5))
    a1.errorbar(x, [ratio[i]["mean"] for i in order], [ratio[i]["std"] for i in order],
                marker="o", capsize=3, label="ours (5 runs, +- 1 std)")
    a1.axhline(2.3, color="k", ls="--", lw=1, label="paper: 2.3")
    a1.set(xlabel="ball placement (fraction of the stroke)", ylabel="ratio learned / initial")
    a1.legend(fontsize=8)
    for s, label in ((init, "initial"), (learned, "learned")):
        a2.errorbar(x, [s[i]["mean"] for i in order], [s[i]["std"] for i in order],
                    marker="o", capsize=3, label=label)
    a2.set(xlabel="ball placement (fraction of the stroke)", ylabel="ball momentum [kg m/s]")
    a2.legend(fontsize=8)
    for a in (a1, a2):
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def export(folder: Path, runs: list[dict], med: dict, out: Path) -> dict:
    """The median run's policy as ``out``, with the pictures of all the condition's runs."""
    from dataclasses import fields

    from hoapstack.cluster.sweep import Point, Sweep
    from hoapstack.learning.export import load_learned
    from hoapstack.learning.report import finish

    spec = json.loads((folder / "sweep.json").read_text())
    sweep = Sweep.make(spec["axes"])
    point = Point(**{f.name: med["point"][f.name] for f in fields(Point)})
    config = sweep.config(point)
    policy = load_learned(med["folder"] / "learned.npz").policy()
    meta = {"algo": config.algo, "seed": config.seed, "episodes": med["episodes"],
            "runs": len(runs), "workers": 1, "model_error": point.model_error,
            "plant_error": "nominal", "train_wall_s": med["train_wall_s"],
            "exported": f"median of {len(runs)} runs of the sweep {folder.name}"}
    return finish(out, out.with_name(out.stem + "_run"), policy, config.env,
                  [r["returns"] for r in runs], [r["momentum"] for r in runs], meta, workers=2)


def reevaluated_rows(by: dict[str, list[dict]], label: str, beta: float | None = None,
                     gain: float | None = None) -> list[dict]:
    """Every run's learned.npz evaluated again (5 runs from +-10 mm starts, its own model
    error) on the backend's default step, the 0.2 ms reference; with ``beta`` the
    controller's measured-ZMP share and with ``gain`` the compensation gain set too."""
    from dataclasses import replace

    from hoapstack.learning.evaluate import evaluate, learned_task
    from hoapstack.wholebody.controller import ControllerConfig

    rows = []
    for condition, runs in by.items():
        figures = []
        for r in runs:
            policy, spec = learned_task(r["folder"] / "learned.npz", "dart", {},
                                        r["point"]["model_error"], zmp_feedback=beta)
            if gain is not None:
                controller = ControllerConfig(zmp_feedback=beta, zmp_gain=gain)
                spec = replace(spec, options=spec.options | {"controller": controller})
            figures.append(evaluate(policy, spec, 5, EVAL_SPREAD, workers=2).as_dict())
            print(f"  {r['folder'].name}: {label}: {figures[-1]['momentum_learned']:.4f} "
                  f"kg m/s, falls {figures[-1]['fell_rate']:.2f}", file=sys.stderr)
        rows.append({"condition": f"{condition} {label}", "runs": len(runs),
                     "episodes": runs[0]["episodes"], "plateau_episode": "-",
                     "train_return_50": stats([np.nan]), "train_fall_rate": stats([np.nan]),
                     **{k: stats([f[k] for f in figures])
                        for k in ("momentum_initial", "momentum_learned", "ratio",
                                  "fell_rate")}})
        if rows[-1]["momentum_initial"]["mean"] < MISSED:
            rows[-1]["ratio"] = stats([])
    return rows


def blend(text: str) -> tuple[float, float]:
    """``BETA[,K]``: the measured-ZMP share in [0, 1] and the compensation gain (> 0)."""
    beta, _, gain = text.partition(",")
    try:
        b, k = float(beta), float(gain or 0.05)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected BETA[,K] numbers, got {text!r}") from None
    if not (0.0 <= b <= 1.0 and k > 0.0):
        raise argparse.ArgumentTypeError(f"need 0 <= BETA <= 1 and K > 0, got {text!r}")
    return b, k


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--main", type=Path, required=True)
    p.add_argument("--placement", type=Path)
    p.add_argument("--paper", type=Path)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--export", type=Path, help="write the median nominal run's policy here")
    p.add_argument("--zmp-feedback", type=blend, metavar="BETA[,K]",
                   help="evaluate the main runs again with this measured-ZMP share (and gain)")
    p.add_argument("--reference-eval", action="store_true",
                   help="evaluate the main runs again on the 0.2 ms reference step (runs "
                        "trained on the training step: their sweep evaluated on it)")
    args = p.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    summary = {}
    for name in ("main", "placement", "paper"):
        folder = getattr(args, name)
        if folder is None:
            continue
        by = load(folder)
        rows = [row(c, runs) for c, runs in by.items()]
        print(f"\n{name} ({folder}):\n")
        print_rows(rows)
        summary[name] = rows
        if name == "main":
            condition_curves(args.out / "fig5_momentum.png",
                             {c: [r["momentum"] for r in runs] for c, runs in by.items()},
                             title="ball momentum per episode (actor-critic)")
            nominal = next(runs for c, runs in by.items() if "model_error=nominal" in c)
            med = median_run(nominal)
            shutil.copy(med["folder"] / "run" / "policy.png", args.out / "fig6_policy.png")
            summary["median_nominal_run"] = str(med["folder"])
            print(f"\nmedian nominal run: {med['folder']}")
            if args.export:
                done = export(folder, nominal, med, args.export)
                print(f"exported {done['out']}: momentum {done['momentum_learned']:.4f} "
                      f"kg m/s (initial {done['momentum_initial']:.4f})")
            if args.reference_eval:
                rows = reevaluated_rows(by, "reference")
                print("\nmain, evaluated on the 0.2 ms reference:\n")
                print_rows(rows)
                summary["reference_eval"] = rows
            if args.zmp_feedback is not None:
                beta, gain = args.zmp_feedback
                rows = reevaluated_rows(by, f"beta={beta:g} k={gain:g}", beta, gain)
                print(f"\nmain, evaluated with zmp_feedback {args.zmp_feedback}:\n")
                print_rows(rows)
                summary["zmp_feedback"] = rows
        if name == "placement":
            placement_figure(args.out / "placement.png", by)
    (args.out / "results.json").write_text(json.dumps(summary, indent=1, default=str) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
