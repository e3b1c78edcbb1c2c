"""Issue 14's claims as slow tests, with statistics over 5 runs (docs/results.md).

``python -m pytest -m slow tests/learning/test_paper_claims.py`` runs the sweeps of
docs/results.md (hours on 2 cores) into ``$HOAPSTACK_PAPER_RUNS`` (default: a temporary
folder). The sweeps are resumable: pointed at the folders the docs were made from
(``HOAPSTACK_PAPER_RUNS=runs``), complete runs are not re-run and only the claims are checked.

The thresholds were fixed with the settings, before any run was looked at. A claim holds when
the lower end of the 95 % interval of the 5-run mean (Student t, 4 degrees of freedom) clears it,
so one lucky seed cannot carry it.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from hoapstack.cli import main

T_95_4DOF = 2.776  # two-sided 95 % Student t quantile, 4 degrees of freedom
MAIN = ["--algos", "ac", "--seeds", "0-4", "--episodes", "150", "--workers", "1",
        "--model-errors", "none,tip_mass_x2,body_com_x_plus_1cm"]
PLACEMENT = ["--algos", "ac", "--seeds", "0-4", "--episodes", "50", "--workers", "1",
             "--ball-placements", "0.5,0.6,0.7,0.8,0.9"]


def lower_end(values) -> float:
    """Lower end of the 95 % interval of the mean of ``values``: m - t s / sqrt(n)."""
    v = np.asarray(values, dtype=float)
    return float(v.mean() - T_95_4DOF * v.std(ddof=1) / np.sqrt(len(v)))


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> Path:
    folder = os.environ.get("HOAPSTACK_PAPER_RUNS")
    return Path(folder) if folder else tmp_path_factory.mktemp("paper")


def _sweep(folder: Path, flags: list[str]) -> dict[str, list[dict]]:
    """The sweep's points by condition (run first, unless complete)."""
    assert main(["sweep", *flags, "--out", str(folder), "--json"]) == 0
    points = json.loads((folder / "results.json").read_text())["points"]
    by: dict[str, list[dict]] = {}
    for p in points:
        by.setdefault(p["condition"], []).append(p["figures"])
    assert all(len(v) == 5 for v in by.values())
    return by


@pytest.fixture(scope="module")
def main_sweep(runs) -> dict[str, list[dict]]:
    return _sweep(runs / "main", MAIN)


@pytest.mark.slow
@pytest.mark.timeout(4 * 3600)
def test_the_actor_critic_doubles_the_momentum_over_five_runs(main_sweep):
    """Default task, nominal model: the 95 % interval of the ratio learned / initial lies
    above 2 (the paper: about 2.3), and no evaluation run falls."""
    runs = main_sweep["ac model_error=nominal 150ep"]
    assert lower_end([r["ratio"] for r in runs]) > 2.0
    assert all(r["fell_rate"] == 0.0 for r in runs)


@pytest.mark.slow
@pytest.mark.timeout(4 * 3600)
@pytest.mark.parametrize("error", [
    "tip_mass_x2",
    # measured 2026-12-15 (docs/results.md): seed 2's policy falls in every evaluation run
    # after its punch; the claim stands as written before the runs, marked as failed
    pytest.param("body_com_x_plus_1cm", marks=pytest.mark.xfail(
        strict=True, reason="one run of five learned a policy that falls after the punch")),
])
def test_learning_under_a_model_error_still_reaches_a_good_policy(main_sweep, error):
    """The controller's model wrong (the paper's two errors): the 95 % interval of the learned
    momentum lies above twice the nominal still robot's, and no evaluation run falls. (With
    the hand doubled in the model the still robot misses the ball: its own initial momentum
    is 0, so the nominal one is the reference.)"""
    nominal_initial = np.mean([r["momentum_initial"]
                               for r in main_sweep["ac model_error=nominal 150ep"]])
    runs = main_sweep[f"ac model_error={error} 150ep"]
    assert lower_end([r["momentum_learned"] for r in runs]) > 2.0 * nominal_initial
    assert all(r["fell_rate"] == 0.0 for r in runs)


@pytest.mark.slow
@pytest.mark.timeout(4 * 3600)
def test_learning_helps_wherever_the_ball_stands(runs):
    """Every ball placement 0.5-0.9 of the stroke: the 95 % interval of the ratio lies
    above 1 (how far above is the placement's doing: docs/results.md). Where the still robot
    misses the ball (its momentum 0, the ratio undefined: at 0.9), the interval of the
    learned momentum lies above 0 instead."""
    by = _sweep(runs / "placement", PLACEMENT)
    assert len(by) == 5
    for condition, points in by.items():
        if max(r["momentum_initial"] for r in points) < 1e-4:  # the still robot misses
            assert lower_end([r["momentum_learned"] for r in points]) > 0.0, condition
        else:
            assert lower_end([r["ratio"] for r in points]) > 1.0, condition
