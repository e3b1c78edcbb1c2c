"""The issue's results as slow tests: full training runs through the CLI (tens of minutes)."""

import json

import pytest

from hoapstack.cli import main


def _train_and_eval(tmp_path, capsys, algo, episodes, model_error="nominal"):
    out = tmp_path / "learned.npz"
    assert main(["train", "--backend", "dart", "--algo", algo, "--episodes", str(episodes),
                 "--model-error", model_error, "--out", str(out), "--json"]) == 0
    capsys.readouterr()
    assert main(["eval", "--policy", str(out), "--backend", "dart", "--runs", "5",
                 "--model-error", model_error, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.slow
def test_cmaes_doubles_the_momentum_within_500_episodes(tmp_path, capsys):
    """CMA-ES: learned momentum >= 2x the initial policy's in 500 episodes, no falls."""
    r = _train_and_eval(tmp_path, capsys, "cmaes", 500)
    assert r["momentum_learned"] >= 2.0 * r["momentum_initial"] and r["fell_rate"] == 0.0


@pytest.mark.slow
def test_actor_critic_doubles_the_momentum_within_2000_episodes(tmp_path, capsys):
    """The paper's learner: learned momentum >= 2x the initial policy's in 2000 episodes."""
    r = _train_and_eval(tmp_path, capsys, "ac", 2000)
    assert r["momentum_learned"] >= 2.0 * r["momentum_initial"] and r["fell_rate"] == 0.0


@pytest.mark.slow
@pytest.mark.parametrize("model_error", ["tip_mass_x2", "body_com_x_plus_1cm"])
def test_learning_succeeds_with_the_papers_model_errors(tmp_path, capsys, model_error):
    """With either model error of the paper CMA-ES still learns a clearly stronger punch."""
    r = _train_and_eval(tmp_path, capsys, "cmaes", 500, model_error)
    assert r["momentum_learned"] >= 1.5 * r["momentum_initial"] and r["fell_rate"] == 0.0
