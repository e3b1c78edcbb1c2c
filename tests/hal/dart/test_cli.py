"""``hoapstack sim`` and ``hoapstack bench sim``: one JSON object, one-line errors."""

from __future__ import annotations

import json

import pytest

from hoapstack.cli import main


def _json(capsys, argv) -> dict:
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert out.count("\n") == 1  # exactly one JSON object on stdout
    return json.loads(out)


@pytest.mark.parametrize("backend", ["mock", "dart"])
def test_sim_json_reports_a_standing_run(capsys, backend):
    """sim --json holds the stance and reports fell, com_drift_m, sim_seconds, clamp_count."""
    out = _json(capsys, ["sim", "--duration", "0.3", "--backend", backend, "--json"])
    assert out["fell"] is False
    assert 0 <= out["com_drift_m"] < 1e-3
    assert out["sim_seconds"] == pytest.approx(0.3)
    assert out["clamp_count"] == 0
    assert out["feet_contact_fraction"] == 1.0


def test_sim_with_plant_error_stands_and_says_so(capsys):
    """sim --plant-error runs the perturbed robot and names the preset in its output."""
    out = _json(capsys, ["sim", "--duration", "0.2", "--plant-error", "tip_mass_x2",
                         "--json"])
    assert out["plant_error"] == "tip_mass_x2" and out["model_error"] == "nominal"
    assert out["fell"] is False
    assert out["min_sole_force_n"] > 7.0 * 9.81  # the extra 0.21 kg is carried


def test_sim_with_model_error_keeps_the_robot_and_biases_the_controller(capsys):
    """sim --model-error: the robot is nominal (the soles carry 7.16 kg), the controller's
    model puts the torso CoM 1 cm forward, so it holds the *true* CoM about 3.4 mm behind
    where it thinks it is (m_torso / m x 1 cm)."""
    out = _json(capsys, ["sim", "--duration", "1.0", "--controller", "wholebody",
                         "--model-error", "body_com_x_plus_1cm", "--json"])
    assert out["model_error"] == "body_com_x_plus_1cm" and out["plant_error"] == "nominal"
    assert out["fell"] is False
    assert out["min_sole_force_n"] < 7.3 * 9.81


@pytest.mark.parametrize("argv, needle", [
    (["sim", "--duration", "-1"], "--duration: must be a finite number > 0"),
    (["sim", "--duration", "nan"], "--duration: must be a finite number > 0"),
    (["sim", "--backend", "toaster"], "invalid choice: 'toaster'"),
    (["sim", "--duration", "0.1", "--plant-error", "heavy"], "unknown plant-error preset 'heavy'"),
    (["sim", "--duration", "0.1", "--backend", "mock", "--plant-error", "tip_mass_x2"],
     "--plant-error is not an option of backend 'mock'"),
    (["sim", "--duration", "0.1", "--model-error", "heavy"], "invalid choice: 'heavy'"),
    (["sim", "--duration", "0.1", "--model-error", "tip_mass_x2"],
     "--model-error is the whole-body controller's model error"),
    (["bench", "sim", "--seconds", "0"], "--seconds: must be a finite number > 0"),
])
def test_bad_values_give_one_line_errors(capsys, argv, needle):
    """Bad CLI values exit non-zero with one line on stderr that names the problem."""
    assert main(argv) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]


def test_bench_sim_json_has_real_time_factors(capsys):
    """bench sim --json prints the real-time factors and where a tick's time goes."""
    out = _json(capsys, ["bench", "sim", "--seconds", "0.05", "--json"])
    for key in ("real_time_factor", "physics_real_time_factor", "dart_step_us",
                "breakdown_us_per_tick"):
        assert key in out
    assert out["real_time_factor"] > 0
    assert out["breakdown_us_per_tick"]["dart_step"] > 0
