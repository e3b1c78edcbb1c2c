"""The emulator's DART plant with the toy car, and the lab's measurement of it (the watch)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hoapstack.hal.emulator.assembly import EmulatorConfig, make_plant
from hoapstack.hal.emulator.exceptions import EmulatorError
from hoapstack.hal.emulator.target_watch import write_report


def test_a_car_rolled_into_the_fist_is_measured_after_the_contact_only(model, tmp_path):
    """The car rolls at 0.3 m/s into the held fist and bounces off: the watch sees the
    contact, and its speed is the rebound's (after the contact), below the approach speed
    (the contact creates no energy) and rolling away (+x)."""
    probe = make_plant("dart", model, None, target="car")
    fist = probe.backend.simulation.target.contact.fist_position()
    radius = 0.035
    at = (float(fist[0] + radius + 0.01), float(fist[1]), float(fist[2]))
    config = EmulatorConfig(tmp_path / "hoap2", plant="dart", target="car", target_at=at,
                            target_radius=radius, report=tmp_path / "car.json")
    plant = make_plant("dart", model, None, watch=True, **config.dart_fields())
    assert plant.backend.ball_mass() == 0.05
    plant.backend.set_ball_state(at, (-0.3, 0.0, 0.0))
    plant.servo(True)
    hold = np.array(plant.backend.read().q)
    for _ in range(150):
        plant.tick(hold)
    report = plant.watch.report()
    assert report["target"] == "car" and report["touched"] and report["contact_ticks"] > 3
    assert 0.05 < report["speed"] < 0.3
    assert plant.backend.read().truth.ball_velocity[0] > 0.0  # rolling away from the fist
    assert report["momentum"] == pytest.approx(0.05 * report["speed"])
    assert report["t_contact"] == pytest.approx(0.01 / 0.3, abs=0.01)
    trace = report["trace"]
    assert len(trace["t"]) == len(trace["target_vx"]) >= 150 // 5
    path = write_report(report, config.report)
    assert json.loads(path.read_text())["speed"] == report["speed"]


def test_target_options_need_the_dart_plant_and_sane_values(tmp_path):
    link = tmp_path / "hoap2"
    for kwargs in ({"target": "car"}, {"plant_seed": 3}, {"report": tmp_path / "r.json"},
                   {"target_at": (0.2, -0.1, 0.3)}):
        with pytest.raises(EmulatorError, match="needs --plant dart"):
            EmulatorConfig(link, plant="kinematic", **kwargs)
    with pytest.raises(EmulatorError, match="unknown target 'boat'"):
        EmulatorConfig(link, plant="dart", target="boat")
    with pytest.raises(EmulatorError, match="--target-at must be 3 finite"):
        EmulatorConfig(link, plant="dart", target_at=(0.2, float("nan"), 0.3))
    with pytest.raises(EmulatorError, match="--plant-seed must be >= 0"):
        EmulatorConfig(link, plant="dart", plant_seed=-1)
    seeded = EmulatorConfig(link, plant="dart", plant_error="reality_gap", plant_seed=4)
    assert seeded.dart_fields()["plant_error"].noise_seed == 4
    assert not link.exists()
