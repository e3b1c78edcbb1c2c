"""Training runs on the 0.5 ms step unless told otherwise; evaluation stays on the reference."""

from __future__ import annotations

import json

import pytest

from hoapstack.cluster.sweep import Point, Settings, Sweep, SweepError
from hoapstack.cluster.sweep_run import prepare
from hoapstack.constants import REFERENCE_PHYSICS_DT, TRAINING_PHYSICS_DT
from hoapstack.hal.registry import make_config
from hoapstack.learning.task import PunchEnv, punch_spec


def _step(spec) -> float | None:
    return spec.options.get("backend_options", {}).get("physics_dt")


def test_the_training_spec_runs_on_the_training_step_unless_told():
    assert TRAINING_PHYSICS_DT == 0.0005
    assert _step(punch_spec("dart")) == TRAINING_PHYSICS_DT
    assert _step(punch_spec("dart", {"physics_dt": REFERENCE_PHYSICS_DT})) == REFERENCE_PHYSICS_DT
    assert _step(punch_spec("dart", {"servo_model": "implicit"})) is None  # its own 1 ms
    assert _step(punch_spec("mock")) is None  # a backend without a physics step
    env = PunchEnv(**punch_spec("dart").options)
    assert env.task_dict()["physics_dt"] == pytest.approx(TRAINING_PHYSICS_DT)
    assert make_config("dart").step == REFERENCE_PHYSICS_DT  # simulation and eval: reference


def test_a_sweep_trains_on_the_training_step_and_says_so_in_its_folder(tmp_path):
    sweep = Sweep({"tasks": ["short"]}, Settings(workers=1))
    assert _step(sweep.config(Point(task="short", episodes=2)).env) == TRAINING_PHYSICS_DT
    assert sweep.as_dict()["settings"]["physics_dt"] == TRAINING_PHYSICS_DT
    reference = Sweep({"tasks": ["short"]}, Settings(workers=1, physics_dt=0.0002))
    assert _step(reference.config(Point(task="short", episodes=2)).env) == 0.0002
    assert "physics_dt" not in reference.as_dict()["settings"]  # as every earlier sweep


def test_a_folder_from_before_the_setting_resumes_only_on_the_reference_step(tmp_path):
    """An earlier sweep (no physics_dt in sweep.json: it trained on 0.2 ms) is not resumed
    on the new default, which would mix steps; the error names the setting, and the
    reference step resumes it."""
    old = Sweep({"tasks": ["short"]}, Settings(workers=1, physics_dt=0.0002))
    prepare(old, tmp_path)
    held = json.loads((tmp_path / "sweep.json").read_text())
    assert "physics_dt" not in held["settings"]
    with pytest.raises(SweepError, match=r"physics_dt - -> 0.0005"):
        prepare(Sweep({"tasks": ["short"]}, Settings(workers=1)), tmp_path)
    assert prepare(Sweep({"tasks": ["short"]}, Settings(workers=1, physics_dt=0.0002)),
                   tmp_path)


def test_a_bad_sweep_step_is_refused():
    with pytest.raises(SweepError, match="physics_dt must be a positive number"):
        Settings(physics_dt=-1.0)


def test_evaluation_drops_the_training_step_and_keeps_the_robot():
    """A run is evaluated (and its nominal run recorded) on the reference simulation, on the
    robot and task it trained on."""
    from hoapstack.learning.task import evaluation_spec, training_step

    spec = punch_spec("dart", {"plant_error": "tip_mass_x2"}, model_error="tip_mass_x2")
    assert training_step(spec) == TRAINING_PHYSICS_DT
    ev = evaluation_spec(spec)
    assert ev.options["backend_options"] == {"plant_error": "tip_mass_x2"}
    assert training_step(ev) is None and ev.options["model_error"] == "tip_mass_x2"
    assert ev.options["task"] == spec.options["task"]
    implicit = evaluation_spec(punch_spec("dart", {"servo_model": "implicit"}))
    assert "backend_options" not in implicit.options
    assert PunchEnv(**ev.options).task_dict()["physics_dt"] == pytest.approx(REFERENCE_PHYSICS_DT)
