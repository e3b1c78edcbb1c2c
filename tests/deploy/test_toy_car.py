"""The paper's hardware experiment, emulated: the learned CoM trajectory replayed open loop
(``deploy --backend hoap2 --mode com-trajectory --task punch``) against ``hoapstack
emulate --plant dart --plant-error reality_gap --target car``; the emulator measures the car.

The fast test is one short replay (to 0.2 s past the impact, a 0.5 s start-up ramp): the fist
drove the car off at a speed a fist can give, the car then rolled as its rolling resistance
says, and the robot stayed up. The slow one runs ``tools/toy_car_experiment.py`` with
several runs of each policy: the learned punch drives the car faster than the initial one,
beyond the spread of the runs.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hoapstack.constants import GRAVITY
from hoapstack.hal.dart.targets import CarConfig
from hoapstack.learning.export import load_learned

ROOT = Path(__file__).resolve().parents[2]
LEARNED = ROOT / "examples" / "learned.npz"
sys.path.insert(0, str(ROOT / "tools"))
import toy_car_experiment as experiment  # noqa: E402

pytestmark = pytest.mark.skipif(not LEARNED.is_file(), reason="no examples/learned.npz")


@pytest.mark.timeout(150)
def test_a_replayed_punch_drives_the_car_and_the_robot_stays_up(tmp_path):
    task = load_learned(LEARNED).task
    at = tuple(float(v) for v in task["ball_position"])
    r = experiment.one_run(LEARNED, tmp_path / "car.json", at, task["task"]["ball_radius"],
                           seed=3, plant_error="reality_gap", ramp=0.5,
                           duration=1.6)  # [s] task clock: the impact is at 1.40 s
    # the robot: no fall by what it sensed, nor by the plant's truth (torso height)
    assert r["deploy"]["fell"] is False and r["deploy"]["ended_held"], r["deploy"]
    assert r["torso_z_min"] > 0.95 * r["torso_z_start"]
    # the car: struck, at most twice the fist's speed (an elastic blow from an infinitely
    # heavy fist; the fist: the stroke's 0.42 m/s plus the body's, the CoM's at most
    # v_max = 0.2 m/s), at least a real push
    punch = task["punch"]
    fist = punch["p"] * 2 * np.pi * punch["frequency"] + task["task"]["v_max"]
    assert r["touched"] and 0.1 < r["speed"] < 2 * fist, r["speed"]
    # after the blow it rolls, slowing at c_rr g (the table's rolling resistance)
    tr = r["trace"]
    t, v = np.asarray(tr["t"]), np.asarray(tr["target_vx"])
    rolling = (t > r["t_peak"] + 0.05) & (v > 0.05)
    assert rolling.sum() > 20
    slope = np.polyfit(t[rolling], v[rolling], 1)[0]
    assert -slope == pytest.approx(CarConfig().rolling_resistance * GRAVITY, rel=0.03)
    assert r["rolled"] > 0.02


@pytest.mark.slow
@pytest.mark.timeout(1800)
def test_the_learned_punch_drives_the_car_faster_beyond_the_spread(tmp_path):
    out = tmp_path / "car"
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / "toy_car_experiment.py"),
                           "--policy", str(LEARNED), "--runs", "3", "--out", str(out)],
                          capture_output=True, text=True, timeout=1700)
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads((out / "toy_car.json").read_text())
    init, learned = result["car_speed"]["initial"], result["car_speed"]["learned"]
    assert result["fell"] == {"initial": 0, "learned": 0}
    assert learned["mean"] - 2 * learned["std"] > init["mean"] + 2 * init["std"], result
    assert len(set(init["speeds"])) == 3  # the runs differ (noise seeds, car offsets)
    assert (out / "toy_car.png").stat().st_size > 10_000
    assert "paper 0.42 m/s" in proc.stdout and "ratio" in proc.stdout
