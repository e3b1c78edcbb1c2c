"""Every figure of docs/results.md, recomputed from the shipped runs (``hoapstack results``).

A results folder (``results/<name>/``, written by ``hoapstack sweep --export``,
:mod:`.sweep_export`) holds each run's per-episode return, momentum and fall flag, and for a
complete run its evaluation and its centre-start figures. This module turns those into one
summary per condition, beside the paper's figures (Matsubara et al. 2008, sec. 6):

- ``ratio_spread``: learned / initial momentum over 5 starts in +-10 mm (the training spread),
  one figure per run; ``ratio_centre``: the same from the centre start (CoM offset 0), the
  paper's comparison (keeping the CoM at its initial point). Each as mean, std over runs and
  the 95 % interval of the mean (Student t, n - 1 degrees of freedom).
- ``plateau_episode``: the first episode at which the mean over runs of the 50-episode moving
  average of the momentum reaches 90 % of its value at the last episode all runs share
  (planned: 2000); None while fewer episodes than planned are done (the figure would be
  measured against an interim value).
- ``impact_com_x`` [m] and ``impact_com_v`` [m/s]: the CoM's forward position (from its place
  at the first decision) and speed at the first fist-ball contact of the learned policy from
  the centre start (the paper: "high velocity when its position is about 0.02 m").
- ``moves_back_first``: runs whose CoM went more than
  :data:`hoapstack.learning.evaluate.BACK_MM` behind its place at the first decision before
  the contact (the paper: "tends to move the CoM backward ... then
  accelerates").
- ``fall_rate``: evaluation runs that fell; ``train_fall_rate``: training episodes that fell.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from hoapstack.exceptions import HoapError

PLATEAU = 0.9  # plateau: this fraction of the final moving average
WINDOW = 50  # [episodes] the moving average of the paper's Fig. 5

# two-sided 95 % Student t quantiles by degrees of freedom (scipy.stats.t.ppf(0.975, df))
T_95 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306,
        9: 2.262}

PAPER = {
    "ratio_centre": "about 2.3 (learned / initial, CoM kept at its initial point)",
    "plateau_episode": "levels off around 2000",
    "impact_com_x": "about 0.02 m",
    "moves_back_first": "yes, from various initial CoM positions",
    "fall_rate": "none reported",
}
"""The paper's figure beside each of ours (sec. 6, Figs. 5 and 8)."""


class ResultsError(HoapError):
    """A results folder that cannot be read (missing, or not an export)."""


@dataclass(frozen=True, slots=True)
class Spread:
    """Mean, standard deviation (ddof 1) and 95 % interval of the mean over ``n`` runs."""

    n: int
    mean: float
    std: float
    low: float
    high: float

    @classmethod
    def of(cls, values) -> Spread | None:
        v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=float)
        if v.size == 0:
            return None
        if v.size == 1:
            return cls(1, float(v[0]), float("nan"), float("nan"), float("nan"))
        std = float(v.std(ddof=1))
        half = T_95.get(v.size - 1, 1.96) * std / math.sqrt(v.size)
        return cls(int(v.size), float(v.mean()), std, float(v.mean() - half),
                   float(v.mean() + half))

    def text(self, digits: int = 2) -> str:
        if self.n == 1:
            return f"{self.mean:.{digits}f} (1 run)"
        return (f"{self.mean:.{digits}f} +- {self.std:.{digits}f} "
                f"[{self.low:.{digits}f}, {self.high:.{digits}f}]")


@dataclass(frozen=True, slots=True)
class Condition:
    """One condition's figures (module docstring)."""

    condition: str
    runs: int
    complete: int
    episodes: int
    planned: int
    zmp_feedback: float | None
    ratio_centre: Spread | None
    ratio_spread: Spread | None
    plateau_episode: int | None
    impact_com_x: Spread | None
    impact_com_v: Spread | None
    moves_back_first: int | None
    fall_rate: float | None
    train_fall_rate: float | None

    def as_dict(self) -> dict:
        return asdict(self)


def moving_average(values, window: int = WINDOW) -> np.ndarray:
    """Mean of the last ``window`` values at each episode (fewer at the start)."""
    v = np.asarray(values, dtype=float)
    c = np.concatenate(([0.0], np.cumsum(v)))
    k = np.arange(1, v.size + 1)
    lo = np.maximum(0, k - window)
    return (c[k] - c[lo]) / (k - lo)


def plateau_episode(momenta: list[np.ndarray], planned: int) -> int | None:
    """First episode (1-based) where the runs' mean moving average reaches :data:`PLATEAU`
    of its value at episode ``planned``; None unless every run has done ``planned``."""
    if not momenta or min(len(m) for m in momenta) < planned:
        return None
    mean = np.mean([moving_average(m[:planned]) for m in momenta], axis=0)
    final = mean[-1]
    if final <= 0:
        return None
    return int(np.argmax(mean >= PLATEAU * final)) + 1


def load(folder: Path) -> tuple[dict, dict, dict[str, dict]]:
    """A results folder's sweep, index and per-run arrays (name -> returns, momentum, fell)."""
    folder = Path(folder)
    index_path = folder / "index.json"
    if not index_path.is_file():
        raise ResultsError(f"{folder}: no index.json; make one with "
                           f"`hoapstack sweep --out SWEEP --export {folder}`")
    index = json.loads(index_path.read_text())
    sweep = json.loads((folder / "sweep.json").read_text())
    arrays = {}
    for run in index["runs"]:
        with np.load(folder / "runs" / f"{run['name']}.npz") as data:
            arrays[run["name"]] = {k: data[k] for k in data.files}
    return sweep, index, arrays


def summarise(folder: Path) -> list[Condition]:
    """One :class:`Condition` per condition of the results folder, in the sweep's order."""
    sweep, index, arrays = load(folder)
    beta = sweep.get("settings", {}).get("zmp_feedback")
    by: dict[str, list[dict]] = {}
    for run in index["runs"]:
        by.setdefault(run["condition"], []).append(run)
    return [_condition(name, runs, arrays, beta) for name, runs in by.items()]


def _condition(name: str, runs: list[dict], arrays: dict, beta) -> Condition:
    complete = [r for r in runs if r["complete"]]
    centre = [r["centre"] for r in complete if "centre" in r]
    momenta = [arrays[r["name"]]["momentum"] for r in runs]
    fell = np.concatenate([arrays[r["name"]]["fell"] for r in runs]) if runs else np.zeros(0)
    planned = max(r["planned"] for r in runs)
    return Condition(
        condition=name, runs=len(runs), complete=len(complete),
        episodes=int(sum(r["episodes"] for r in runs)), planned=int(sum(r["planned"]
                                                                        for r in runs)),
        zmp_feedback=beta,
        ratio_centre=Spread.of(c["ratio"] for c in centre),
        ratio_spread=Spread.of(r["figures"]["ratio"] for r in complete),
        plateau_episode=plateau_episode(momenta, planned) if len(complete) == len(runs)
        else None,
        impact_com_x=Spread.of(c["impact_com_x"] for c in centre),
        impact_com_v=Spread.of(c["impact_com_v"] for c in centre),
        moves_back_first=sum(bool(c["moves_back_first"]) for c in centre) if centre else None,
        fall_rate=(float(np.mean([r["figures"]["fell_rate"] for r in complete]))
                   if complete else None),
        train_fall_rate=float(fell.mean()) if fell.size else None)
