"""``hoapstack bench sim | serial | controller`` at tiny sizes: the figures exist and are
positive finite numbers. Speed is never asserted (the machine is shared)."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from hoapstack.bench import controller, serial, sim

pytestmark = pytest.mark.timeout(180)
ROOT = Path(__file__).resolve().parents[2]


def bench(*args: str) -> dict:
    out = subprocess.run([sys.executable, "-m", "hoapstack.cli", "bench", *args, "--json"],
                         capture_output=True, text=True, timeout=170)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def positive_finite(out: dict, *keys: str) -> None:
    for key in keys:
        value = out[key]
        assert isinstance(value, (int, float)) and math.isfinite(value) and value > 0, \
            f"{key} = {value!r}"


def test_bench_sim_json():
    """Every figure of ``bench sim`` is there; times and real-time factors are > 0."""
    out = bench("sim", "--seconds", "0.05")
    positive_finite(out, "sim_seconds", "physics_dt_s", "dart_step_us",
                    "dart_only_real_time_factor", "physics_real_time_factor",
                    "real_time_factor", "wall_real_time_factor", "tick_us", "cpus",
                    "real_time_factor_with_controller")
    assert out["sim_seconds"] == pytest.approx(0.05)
    assert set(out["breakdown_us_per_tick"]) == {
        "dart_step", "servo_law", "physics_bookkeeping", "sensors_and_checks", "read_frame",
        "write_clamps", "other"}
    positive_finite(out["breakdown_us_per_tick"], "dart_step", "servo_law",
                    "sensors_and_checks", "read_frame", "write_clamps")
    assert set(out["sensors_us_per_tick"]) == {"fetch_and_checks", "sole_sensors",
                                               "imu_torso_contacts"}
    positive_finite(out["sensors_us_per_tick"], "fetch_and_checks", "sole_sensors")
    assert {"python_us_per_tick", "timing", "load_average"} <= set(out)
    assert sim.format_report(out).startswith("DART HOAP-2, explicit servo at")


def test_bench_sim_runs_the_setting_asked_for():
    """--servo-model and --physics-dt reach the world; a bad step is one clear error."""
    out = bench("sim", "--seconds", "0.02", "--servo-model", "implicit")
    assert out["servo_model"] == "implicit" and out["physics_dt_s"] == pytest.approx(0.001)
    bad = subprocess.run([sys.executable, "-m", "hoapstack.cli", "bench", "sim",
                          "--physics-dt", "0.0003"], capture_output=True, text=True, timeout=60)
    assert bad.returncode != 0 and "physics_dt must divide" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1, bad.stderr


def test_bench_serial_json_and_plot(tmp_path):
    """``bench serial`` reports its round trips, loop and link counters, and plots them."""
    png = tmp_path / "rtt.png"
    out = bench("serial", "--ticks", "50", "--plot", str(png))
    positive_finite(out, "ticks", "rtt_p50_us", "rtt_p99_us", "rtt_max_us",
                    "budget_share_p50", "budget_share_p99")
    assert out["plant"] == "kinematic" and out["ticks"] == 50
    assert "samples_us" not in out
    assert out["loop"]["ticks"] == 50 and out["link"]["frames"] >= 50
    positive_finite(out["loop"], "period_p50_us", "exec_p50_us", "budget_us")
    assert png.stat().st_size > 0
    text = serial.format_report(serial.SerialBench(**out))
    assert text.startswith("serial round trip over a pty (kinematic plant, 50 ticks)")


def test_bench_controller_json():
    """``bench controller`` reports live and replayed tick times, the readable reference's
    and how far its commands are from the compiled tick's, and the stages."""
    out = bench("controller", "--ticks", "50", "--no-punch")
    positive_finite(out, "tick_us_p50", "tick_us_p99", "tick_us_max", "tick_us_mean",
                    "replay_us_p50", "replay_us_p99", "replay_us_mean",
                    "reference_replay_us_p50", "reference_replay_us_p99")
    assert out["ticks"] == 49 and out["scenario"] == "stance"  # the first tick is not timed
    assert 0.0 <= out["reference_max_diff"] <= out["goal_max_diff"] == 1e-9
    assert set(out["stages_us"]) == {"pinocchio", "sense", "balance", "tick"}
    positive_finite(out["stages_us"], *out["stages_us"])
    assert out["goal_us"] == {"p50": 50.0, "p99": 150.0} and "tripped" in out
    assert len(out["load_average"]) == 3
    assert controller.format_report(out).startswith("controller tick (stance, 49 ticks)")


def test_bench_modules_are_a_library():
    """The measuring modules do not reach into the command line."""
    for module in (sim, serial, controller):
        assert not hasattr(module, "register") and not hasattr(module, "run")
        assert "hoapstack.commands" not in open(module.__file__).read()


def test_bench_train_json_times_both_executors_on_the_same_episodes():
    """``bench train``: episodes/s of both executors at 1 and 2 workers, the scaling and
    Ray's overhead are finite; both executors returned the same episodes."""
    out = bench("train", "--baseline", "none", "--executor", "local,ray", "--episodes", "2")
    for name in ("local", "ray"):
        positive_finite(out[name]["episodes_per_s"], "1", "2")
        positive_finite(out[name], "scaling")
        assert [r["workers"] for r in out[name]["runs"]] == [1, 2]
    assert math.isfinite(out["overhead"]) and out["overhead"] > -1
    assert out["same_episodes"] is True
    assert len(out["load_average"]) == 3


def test_bench_train_per_core_times_both_trees_on_the_same_episodes(tmp_path):
    """``bench train --baseline DIR``: the probe runs in each tree (a copy of this one's
    package, so a probe that imported the wrong tree fails) on the same episodes, and the
    episodes per core-second and the speedup are positive finite numbers."""
    copy = tmp_path / "tree"
    # numba's cache comes along (its index is keyed by each source's size and mtime, which
    # copytree keeps): without it the copy compiles every kernel again, about a minute
    shutil.copytree(ROOT / "hoapstack", copy / "hoapstack")
    shutil.copytree(ROOT / "robots", copy / "robots")
    out = bench("train", "--baseline", str(copy), "--rounds", "1", "--probe-episodes", "1")
    per_core = out["per_core"]
    assert per_core["baseline"]["tree"] == str(copy.resolve())
    assert per_core["this"]["tree"] == str(ROOT)
    for side in ("this", "baseline"):
        positive_finite(per_core[side], "episodes_per_core_s")
        assert len(per_core[side]["cpu_s_per_episode"]) == 1
    positive_finite(per_core, "speedup")
    assert per_core["same_episodes"] is True


def test_bench_train_refuses_an_unknown_baseline_in_one_line():
    bad = subprocess.run([sys.executable, "-m", "hoapstack.cli", "bench", "train", "--baseline",
                          "no-such-revision"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "no-such-revision" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1, bad.stderr


def test_bench_fidelity_refuses_a_bad_step_before_running():
    """A step that does not divide the tick is one clear line and a non-zero exit."""
    bad = subprocess.run([sys.executable, "-m", "hoapstack.cli", "bench", "fidelity",
                          "--physics-dt", "0.0007"], capture_output=True, text=True, timeout=60)
    assert bad.returncode != 0 and "physics_dt must divide" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1, bad.stderr


def test_bench_vs_prints_both_trees_figures_side_by_side():
    """tools/bench_vs.py against a folder (this tree itself): every default figure of bench
    sim with a median on each side and a finite ratio; a bad baseline is one line, exit 2."""
    tool = ROOT / "tools" / "bench_vs.py"
    out = subprocess.run([sys.executable, str(tool), str(ROOT), "sim", "--seconds", "0.05",
                          "--rounds", "1"], capture_output=True, text=True, timeout=170)
    assert out.returncode == 0, out.stderr
    rows = {line.split()[0]: line.split() for line in out.stdout.splitlines()[1:]}
    assert set(rows) == {"tick_us", "dart_step_us", "real_time_factor",
                         "real_time_factor_with_controller"}
    for row in rows.values():
        assert row[1] == "this" and "baseline" in row and math.isfinite(float(row[-1]))
    bad = subprocess.run([sys.executable, str(tool), "no-such-revision", "sim"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1, bad.stderr


def test_the_episode_probe_reads_a_tree_without_a_training_step(tmp_path):
    """A baseline from before hoapstack.constants (2b8d986) trains on its backend's default:
    the probe's step is 0 there, and this tree's TRAINING_PHYSICS_DT here."""
    from hoapstack.constants import TRAINING_PHYSICS_DT

    old = tmp_path / "old" / "hoapstack"
    old.mkdir(parents=True)
    (old / "__init__.py").write_text("")
    probe = (ROOT / "hoapstack" / "bench" / "episode_probe.py").read_text()
    code = probe.replace('if __name__ == "__main__":', "if False:") + "\nprint(training_step())"
    for tree, step in ((old.parent, 0.0), (ROOT, TRAINING_PHYSICS_DT)):
        out = subprocess.run([sys.executable, "-c", code], cwd=tree, capture_output=True,
                             text=True, timeout=60, env={"PYTHONPATH": str(tree), "PATH": ""})
        assert out.returncode == 0, out.stderr
        assert float(out.stdout) == step
