"""hoapstack sweep --export: what a sweep finished, compact, from a real (short) sweep on DART,
while a run is still unfinished and again once all are complete."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hoapstack.cli import main
from hoapstack.cluster.sweep import Settings, Sweep
from hoapstack.cluster.sweep_run import RESULT, run_sweep
from hoapstack.learning.rollout import local_pool
from hoapstack.learning.train import Trainer, saved_config


def _history(run):
    return Trainer(saved_config(run / "run"), run / "run", resume=True).history


def test_export_writes_each_runs_episodes_and_the_median_learned_file(tmp_path, capsys):
    sweep = Sweep.make({"algos": "ac", "seeds": "0-1", "tasks": "short", "episodes": [2]},
                       Settings(workers=1, eval_runs=1, checkpoint_every=1))
    out, dest = tmp_path / "sw", tmp_path / "results"
    assert run_sweep(sweep, out, local_pool, progress=False, stop_after=3) is None
    first, second = (out / "runs" / p.name(sweep.axis_names) for p in sweep.points())
    assert (first / RESULT).is_file() and not (second / RESULT).is_file()

    assert main(["sweep", "--out", str(out), "--export", str(dest)]) == 0
    assert "2 of 2 run(s)" in (printed := capsys.readouterr().out)
    assert "1 complete, 3 of 4 episodes (75.0 %)" in printed
    index = json.loads((dest / "index.json").read_text())
    assert (index["points"], index["planned"]) == (2, 4)
    by_name = {e["name"]: e for e in index["runs"]}
    assert by_name[first.name]["complete"] and by_name[first.name]["episodes"] == 2
    assert not by_name[second.name]["complete"] and by_name[second.name]["episodes"] == 1
    result = json.loads((first / RESULT).read_text())
    assert by_name[first.name]["figures"] == result["figures"]
    for run in (first, second):
        held, h = np.load(dest / "runs" / f"{run.name}.npz"), _history(run)
        assert held["returns"] == pytest.approx(h.returns, rel=1e-6)
        assert held["momentum"] == pytest.approx(h.momentum, rel=1e-6)
        assert held["fell"].tolist() == list(h.fell) and held["fell"].dtype == bool
    assert not (dest / "learned").exists()

    assert run_sweep(sweep, out, local_pool, progress=False) is not None
    assert main(["sweep", "--out", str(out), "--export", str(dest), "--export-learned"]) == 0
    index = json.loads((dest / "index.json").read_text())
    assert all(e["complete"] and e["episodes"] == 2 for e in index["runs"])
    (condition, median), = index["learned"].items()
    learned = [json.loads((r / RESULT).read_text())["figures"]["momentum_learned"]
               for r in (first, second)]
    assert median == (first, second)[int(np.argsort(learned)[0])].name
    copied = dest / "learned" / f"{median.rsplit('_seed', 1)[0]}.npz"
    assert copied.read_bytes() == (out / "runs" / median / "learned.npz").read_bytes()
    size = sum(f.stat().st_size for f in dest.rglob("*.npz") if f.parent.name == "runs")
    assert size < 20_000  # compact: the per-episode figures only

    # each complete run's centre start, simulated again: the learned file's own nominal run
    for entry in index["runs"]:
        meta = json.loads(str(np.load(out / "runs" / entry["name"] / "learned.npz")
                              ["meta_json"]))
        centre = entry["centre"]
        assert centre["momentum_learned"] == pytest.approx(meta["momentum_nominal"], abs=1e-9)
        assert centre["momentum_initial"] == pytest.approx(meta["momentum_initial"], abs=1e-9)
        assert centre["impact_t"] is not None and centre["momentum_learned"] > 0  # it hit

    # hoapstack results reads the export: one condition, both runs, the figures above
    capsys.readouterr()
    assert main(["results", str(dest), "--json"]) == 0
    (rows,) = json.loads(capsys.readouterr().out).values()
    (row,) = rows
    assert (row["runs"], row["complete"], row["episodes"], row["planned"]) == (2, 2, 4, 4)
    ratios = [e["centre"]["ratio"] for e in index["runs"]]
    assert row["ratio_centre"]["mean"] == pytest.approx(np.mean(ratios))
    assert row["plateau_episode"] in (1, 2)


def test_export_of_a_folder_without_a_sweep_fails_in_one_line(tmp_path, capsys):
    assert main(["sweep", "--out", str(tmp_path), "--export", str(tmp_path / "r")]) != 0
    assert "no sweep.json, not a sweep folder" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()
