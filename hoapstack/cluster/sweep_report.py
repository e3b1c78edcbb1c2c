"""The end of a sweep: figures per condition (mean +- std over seeds), a table, the plots.

Per point (``result.json`` in its folder) the figures are the evaluation's (``hoapstack
eval``: the learned and the initial policy's ball momentum over ``eval_runs``
deterministic runs, their ratio, the learned policy's fall rate) and the training's (ball
momentum over the last 50 episodes, the fraction of training episodes that fell). Per
condition each is given as mean +- std over its seeds (std with ddof = 0, as ``eval``).
Everything is written to a temporary name and renamed, so a file is whole or absent.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

FIGURES: tuple[tuple[str, str], ...] = (
    ("momentum_initial", "initial [kg m/s]"),
    ("momentum_learned", "learned [kg m/s]"),
    ("ratio", "ratio"),
    ("fell_rate", "fell rate"),
    ("train_momentum_50", "training, last 50 [kg m/s]"),
    ("train_fall_rate", "training fall rate"),
)
"""Figure key of a point's result -> its column in the table."""


def write_atomic(path: Path, text: str) -> Path:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
    return path


def finite(value):
    """``value`` with every NaN or infinity replaced by None (strict JSON), recursively."""
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(v) for v in value]
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def write_json(path: Path, obj) -> Path:
    return write_atomic(path, json.dumps(finite(obj), indent=1, allow_nan=False) + "\n")


def conditions(results: list[dict]) -> list[dict]:
    """Per condition (in sweep order): runs, and mean and std of every figure."""
    groups: dict[str, list[dict]] = {}
    for r in results:
        groups.setdefault(r["condition"], []).append(r)
    out = []
    for name, rs in groups.items():
        row: dict = {"condition": name, "runs": len(rs), "seeds": [r["point"]["seed"] for r in rs]}
        for key, _ in FIGURES:
            values = np.array([np.nan if r["figures"][key] is None else r["figures"][key]
                               for r in rs], dtype=float)
            row[key] = {"mean": float(np.nanmean(values)), "std": float(np.nanstd(values))}
        out.append(row)
    return out


def table(rows: list[dict]) -> str:
    """The Markdown table: one row per condition, each figure as mean +- std."""
    head = ["condition", "runs", *[label for _, label in FIGURES]]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in rows:
        cells = [row["condition"], str(row["runs"])]
        cells += [f"{row[k]['mean']:.4f} +- {row[k]['std']:.4f}" for k, _ in FIGURES]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _figure(path: Path, curves: dict[str, list[list[float]]], **kw) -> Path:
    from hoapstack.learning import plots  # matplotlib: only when a figure is drawn

    tmp = path.with_name(path.stem + ".tmp.png")
    plots.condition_curves(tmp, curves, **kw)
    os.replace(tmp, path)
    return path


def write_report(out: Path, sweep: dict, results: list[dict]) -> dict:
    """results.json, results.md and the averaged Fig. 5 (reward and momentum) in ``out``."""
    rows = conditions(results)
    momentum: dict[str, list[list[float]]] = {}
    reward: dict[str, list[list[float]]] = {}
    for r in results:
        momentum.setdefault(r["condition"], []).append(r["momentum"])
        reward.setdefault(r["condition"], []).append(r["returns"])
    _figure(out / "momentum_curve.png", momentum, title="ball momentum per episode")
    _figure(out / "learning_curve.png", reward, ylabel="reward per episode",
            title="reward per episode")
    md = (f"# Sweep results ({len(results)} runs, {len(rows)} conditions)\n\n"
          "Mean +- std over the seeds of each condition. Initial / learned: ball momentum "
          "of the initial and the learned policy, deterministic evaluation; training: the "
          "last 50 training episodes.\n\n" + table(rows))
    write_atomic(out / "results.md", md)
    points = [{k: v for k, v in r.items() if k not in ("momentum", "returns")}
              for r in results]
    summary = {"sweep": sweep, "points": points, "conditions": rows,
               "figures": ["momentum_curve.png", "learning_curve.png"], "table": "results.md"}
    write_json(out / "results.json", summary)
    return summary
