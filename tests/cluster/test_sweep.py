"""hoapstack sweep: a short sweep on DART, interrupted and resumed; its table; bad input."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys

import numpy as np
import pytest

from hoapstack.cli import main
from hoapstack.cluster.sweep import Settings, Sweep, parse_seeds
from hoapstack.cluster.sweep_run import CLAIM, EVAL_SPREAD, LOG, RESULT, claim, run_sweep
from hoapstack.learning.evaluate import evaluate, learned_task
from hoapstack.learning.rollout import local_pool
from hoapstack.learning.train import CHECKPOINT, saved_config


def test_a_short_sweep_is_interrupted_resumed_and_tabled(tmp_path):
    """2 seeds x 2 model errors, 2 CMA-ES generations each: stopped inside the second run,
    left alone while another live process claims it, taken over once that process died,
    resumed without re-running the first, and the table holds the runs' own figures."""
    sweep = Sweep.make({"algos": "cmaes", "model_errors": "none,tip_mass_x2", "seeds": "0-1",
                        "tasks": "short", "episodes": [4]},
                       Settings(workers=1, eval_runs=1, cma_popsize=2))
    out = tmp_path / "sw"
    assert run_sweep(sweep, out, local_pool, progress=False, stop_after=3) is None
    runs = sorted((out / "runs").iterdir())
    first, second = (out / "runs" / p.name(sweep.axis_names) for p in sweep.points()[:2])
    assert (first / RESULT).is_file() and not (second / RESULT).is_file()
    assert saved_config(second / "run").seed == 1 and (second / "run" / CHECKPOINT).is_file()
    assert not (out / "results.json").exists() and not (out / "results.md").exists()
    stamp = {f: (first / f).stat().st_mtime_ns for f in (RESULT, "learned.npz")}

    with subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"]) as other:
        try:  # another sweep process (alive, this host) holds the second run
            (second / CLAIM).write_text(f"{socket.gethostname()} {other.pid}")
            checkpoint = (second / "run" / CHECKPOINT).stat().st_mtime_ns
            assert run_sweep(sweep, out, local_pool, progress=False) == {
                "pending": [second.name]}
            assert (second / "run" / CHECKPOINT).stat().st_mtime_ns == checkpoint
            assert not (out / "results.json").exists()
        finally:
            other.kill()
    assert f"skip {second.name} (another process runs it)" in (out / LOG).read_text()
    summary = run_sweep(sweep, out, local_pool, progress=False)  # its claim: taken over
    assert summary is not None
    log = (out / LOG).read_text()
    assert f"skip {first.name}" in log and f"resume {second.name} at 2" in log
    assert log.count(f"start {first.name}") == 1 and log.count(f"start {second.name}") == 1
    assert not any((out / "runs").glob(f"*/{CLAIM}"))  # every claim released
    assert {f: (first / f).stat().st_mtime_ns for f in stamp} == stamp
    runs = sorted((out / "runs").iterdir())
    assert len(runs) == 4 and all((r / RESULT).is_file() and (r / "learned.npz").is_file()
                                  for r in runs)

    results = json.loads((out / "results.json").read_text())
    table = (out / "results.md").read_text()
    assert len(results["conditions"]) == 2
    for row in results["conditions"]:
        mine = [json.loads((r / RESULT).read_text()) for r in runs]
        mine = [m for m in mine if m["condition"] == row["condition"]]
        assert row["runs"] == 2 == len(mine) and sorted(row["seeds"]) == [0, 1]
        learned = np.array([m["figures"]["momentum_learned"] for m in mine])
        assert row["momentum_learned"]["mean"] == pytest.approx(learned.mean(), abs=1e-15)
        assert row["momentum_learned"]["std"] == pytest.approx(learned.std(), abs=1e-15)
        assert learned.min() > 0
        line = next(x for x in table.splitlines() if x.startswith(f"| {row['condition']} |"))
        assert f"{learned.mean():.4f} +- {learned.std():.4f}" in line
        for m in mine:  # the per-run figure is the run's own evaluation
            assert m["figures"]["momentum_learned"] == m["eval"]["momentum_learned"]
            assert m["episodes"] == 4 and len(m["momentum"]) == 4
    assert "tip_mass_x2" in table
    # a run's figures are what `hoapstack eval` gives for its learned.npz
    last = json.loads((runs[-1] / RESULT).read_text())
    policy, spec = learned_task(runs[-1] / "learned.npz", "dart", {},
                                last["point"]["model_error"])
    fresh = evaluate(policy, spec, runs=1, spread=EVAL_SPREAD).as_dict()
    # JSON holds a ratio over a zero initial momentum (the still robot misses the ball
    # with the hand doubled in the model) as null
    assert {k: None if v == float("inf") else v for k, v in fresh.items()} == last["eval"]
    for png in ("momentum_curve.png", "learning_curve.png"):
        assert (out / png).stat().st_size > 5000


def test_seeds_parse_as_lists_and_ranges():
    assert parse_seeds("0-4") == [0, 1, 2, 3, 4]
    assert parse_seeds("0,1,2") == [0, 1, 2] and parse_seeds([3, 5]) == [3, 5]
    assert parse_seeds(7) == [7]


BAD = [
    ('[axes]\ncolours = ["red"]\n', "unknown sweep axis 'colours'"),
    ('[axes]\nmodel_errors = ["heavy"]\n', "heavy"),
    ('[axes]\nseeds = "4-1"\n', "seed range '4-1' runs backwards"),
    ('[axes]\nseeds = "a-b"\n', "seeds 'a-b'"),
    ('[axes]\nplant_errors = ["x"]\n', "plant_errors: unknown plant-error preset 'x'"),
    ('[axes]\nalgos = ["ppo"]\n', "unknown learner 'ppo'"),
    ('[axes]\nseeds = [0]\n[settings]\nspeed = 3\n', "unknown sweep setting 'speed'"),
    ('[axes]\nalgos = ["cmaes"]\nseeds = [0]\nepisodes = [5]\n',
     "episodes 5 < the CMA-ES population 17"),
    ('[axes]\nball_placements = [1.5]\n', "ball_placements: 1.5"),
    ('[axis]\nseeds = [0]\n', "unknown key 'axis'"),
    ('[axes\n', "not TOML"),
]


@pytest.mark.parametrize("text, message", BAD)
def test_bad_sweep_files_fail_in_one_line_and_write_nothing(tmp_path, capsys, text, message):
    """An unknown axis, value or setting, a bad seed range: one line naming it, exit 1, no
    sweep folder."""
    path = tmp_path / "s.toml"
    path.write_text(text)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and message in err, err
    assert not out.exists()


def test_bad_flags_and_an_unreachable_cluster_write_nothing(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["sweep", "--seeds", "0-x", "--out", str(out)]) == 1
    assert "seeds '0-x'" in capsys.readouterr().err
    assert main(["sweep", "--out", str(out)]) == 1
    assert "at least one axis" in capsys.readouterr().err
    assert main(["sweep", "--seeds", "0", "--out", str(out), "--executor", "ray",
                 "--ray-address", "127.0.0.1:9"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "127.0.0.1:9 is unreachable" in err
    assert not out.exists()


def test_a_sweep_file_and_flags_make_the_points_and_settings(tmp_path):
    """The file's axes and settings, a flag overriding an axis; one readable folder per point."""
    from hoapstack.cli import build_parser
    from hoapstack.commands.sweep import make_sweep

    path = tmp_path / "s.toml"
    path.write_text('out = "from_file"\n[axes]\nalgos = ["ac", "cmaes"]\nseeds = "0-4"\n'
                    'model_errors = ["none", "body_com_x_plus_1cm"]\nepisodes = [34]\n'
                    '[settings]\nworkers = 3\ncma_popsize = 17\n')
    args = build_parser().parse_args(["sweep", str(path), "--seeds", "7,8", "--eval-runs", "2"])
    sweep, out = make_sweep(args)
    assert out.name == "from_file"
    assert sweep.settings.workers == 3 and sweep.settings.eval_runs == 2
    points = sweep.points()
    assert len(points) == 2 * 2 * 2 and {p.seed for p in points} == {7, 8}
    names = [p.name(sweep.axis_names) for p in points]
    assert len(set(names)) == 8
    assert "ac_model_error-body_com_x_plus_1cm_34ep_seed8" in names
    cfg = sweep.config(points[-1])
    assert (cfg.algo, cfg.seed, cfg.episodes, cfg.workers) == ("cmaes", 8, 34, 3)
    assert cfg.env.options["model_error"] == "body_com_x_plus_1cm"


def test_model_and_plant_error_axes_reach_the_controller_model_and_the_robot():
    """model_errors make the controller's model wrong, plant_errors the simulated robot."""
    sweep = Sweep.make({"model_errors": "tip_mass_x2", "plant_errors": "none,reality_gap",
                        "seeds": "0", "episodes": [34]})
    nominal_robot, gap = (sweep.config(p) for p in sweep.points())
    for cfg in (nominal_robot, gap):
        assert cfg.env.options["model_error"] == "tip_mass_x2"
    assert "plant_error" not in nominal_robot.env.options.get("backend_options", {})
    assert gap.env.options["backend_options"]["plant_error"] == "reality_gap"


def test_a_claim_is_held_by_a_live_process_and_taken_over_from_a_dead_one(tmp_path):
    """claim(): this process's own claim holds; a live process's or another host's is left
    alone; a dead process's on this host is taken over."""
    folder = tmp_path / "point"
    assert claim(folder) and claim(folder)  # ours, twice
    (folder / CLAIM).write_text(f"{socket.gethostname()} {os.getppid()}")  # alive
    assert not claim(folder)
    (folder / CLAIM).write_text(f"elsewhere.example {os.getpid()}")  # can't tell: respect
    assert not claim(folder)
    with subprocess.Popen([sys.executable, "-c", "pass"]) as done:
        done.wait()
    (folder / CLAIM).write_text(f"{socket.gethostname()} {done.pid}")  # died here
    assert claim(folder)
    assert (folder / CLAIM).read_text() == f"{socket.gethostname()} {os.getpid()}"
    (folder / CLAIM).write_text("")  # created, never written: its process died in between
    os.utime(folder / CLAIM, (0, 0))
    assert claim(folder)
