"""The paper's claims as slow tests, with statistics over 5 runs (docs/results.md).

Two tables: the default (compressed) task at 150 episodes, the fast one (issue 14), and the
paper's task at its scale, 2000 episodes with its measured-ZMP law (issue 23,
docs/paper_pilot.md; the paper-task sweep lives in ``$HOAPSTACK_PAPER_RUNS/paper``).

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
    # Measured 2026-12-15 on the 0.2 ms step (docs/results.md): seed 2's policy fell in
    # every evaluation run after its punch, and this claim was marked failed (a strict xfail).
    # The sweep now trains on today's 0.5 ms training step (TRAINING_PHYSICS_DT), a different
    # simulation of the same task, so the 0.2 ms verdict does not judge it: the claim stands
    # as written, unmarked, for today's defaults, and a failure is reported, not retuned.
    "body_com_x_plus_1cm",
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


# -- the paper's task at its scale (issue 23; thresholds fixed 2026-12-22 17:00 UTC, before
#    the first of its runs finished, with the settings of docs/paper_pilot.md) ------------
PAPER_ERRORS = ("tip_mass_x2", "body_com_x_plus_1cm", "wholebody_com_x_plus_1cm")
PAPER = ["--algos", "ac", "--tasks", "paper", "--seeds", "0-4", "--episodes", "2000",
         "--zmp-feedback", "1", "--workers", "1",
         "--model-errors", ",".join(("nominal", *PAPER_ERRORS))]
PAPER_RATIO = 1.5  # the paper: about 2.3; the claim: clearly above the still robot


@pytest.fixture(scope="module")
def paper_sweep(runs) -> Path:
    """The paper-task sweep's folder, run first unless complete (about 14 h on 2 cores)."""
    folder = runs / "paper"
    assert main(["sweep", *PAPER, "--out", str(folder), "--json"]) == 0
    return folder


def _centre_start(folder: Path, condition: str) -> list[tuple[float, float]]:
    """(initial, learned) momentum from the centre start (CoM offset 0, as the paper
    compares) of each complete run of ``condition``, with that run's controller model."""
    from hoapstack.learning.evaluate import evaluate, learned_task

    out = []
    for result in sorted((folder / "runs").glob("*/result.json")):
        point = json.loads(result.read_text())
        if point["point"]["model_error"] != condition:
            continue
        policy, spec = learned_task(result.parent / "learned.npz", model_error=condition)
        ev = evaluate(policy, spec, runs=1, spread=0.0)
        out.append((float(ev.momentum_initial[0]), float(ev.momentum_learned[0])))
    assert len(out) == 5, f"{condition}: {len(out)} complete runs, not 5"
    return out


def _figures(folder: Path, condition: str) -> list[dict]:
    points = [json.loads(p.read_text()) for p in sorted((folder / "runs").glob("*/result.json"))]
    return [p["figures"] for p in points if p["point"]["model_error"] == condition]


@pytest.mark.slow
@pytest.mark.timeout(16 * 3600)
def test_paper_task_learned_punch_beats_the_still_robot_from_the_centre_start(paper_sweep):
    """The paper's task and law, nominal model, 2000 episodes: from the centre start the 95 %
    interval of learned / initial momentum lies above 1.5, and no evaluation run falls."""
    pairs = _centre_start(paper_sweep, "nominal")
    assert lower_end([learned / initial for initial, learned in pairs]) > PAPER_RATIO
    assert all(f["fell_rate"] == 0.0 for f in _figures(paper_sweep, "nominal"))


@pytest.mark.slow
@pytest.mark.timeout(16 * 3600)
@pytest.mark.parametrize("error", PAPER_ERRORS)
def test_paper_task_learns_under_each_model_error(paper_sweep, error):
    """The controller's model wrong: from the centre start the 95 % interval of the learned
    momentum lies above 1.5 x the nominal still robot's (the still robot with a wrong model
    may miss the ball, so the nominal one is the reference), and no evaluation run falls."""
    still = np.mean([initial for initial, _ in _centre_start(paper_sweep, "nominal")])
    learned = [m for _, m in _centre_start(paper_sweep, error)]
    assert lower_end(learned) > PAPER_RATIO * still
    assert all(f["fell_rate"] == 0.0 for f in _figures(paper_sweep, error))
