"""Tests of the train and eval subcommands' argument handling (no simulation)."""

import numpy as np

from hoapstack.cli import main


def test_eval_rejects_a_damaged_policy_file_in_one_line(tmp_path, capsys):
    """A damaged learned.npz ends eval with exit 1 and a one-line error naming the file."""
    bad = tmp_path / "learned.npz"
    np.savez(bad, theta=np.zeros(100))
    blob = bad.read_bytes()
    bad.write_bytes(blob[: len(blob) // 2])
    assert main(["eval", "--policy", str(bad)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "learned.npz" in err and "truncated" in err


def test_bad_values_are_usage_errors(capsys):
    """Unknown model errors and out-of-range values fail with a message listing what is valid."""
    assert main(["train", "--model-error", "heavy"]) == 2
    assert "invalid choice: 'heavy'" in capsys.readouterr().err
    assert main(["train", "--plant-error", "heavy"]) == 1
    assert "valid: nominal, tip_mass_x2" in capsys.readouterr().err
    assert main(["train", "--episodes", "0"]) == 2
    assert main(["eval", "--policy", "x.npz", "--spread", "1"]) == 2
    assert main(["train", "--algo", "ppo"]) == 2


def _saved_run(folder, task: str = "paper"):
    """A run folder whose checkpoint holds a training configuration (its settings only)."""
    import pickle

    from hoapstack.learning.task import punch_spec
    from hoapstack.learning.train import CHECKPOINT, TrainConfig

    folder.mkdir()
    config = TrainConfig(episodes=10, seed=3, env=punch_spec("dart", task=task))
    with open(folder / CHECKPOINT, "wb") as fh:
        pickle.dump({"config": config}, fh)
    return config


def test_resume_refuses_options_that_would_change_the_run(tmp_path, capsys):
    """--resume continues a run with its own settings: a task, ZMP feedback or backend option
    given too would be ignored, so the command refuses (exit 2), naming each, in one line."""
    _saved_run(tmp_path / "run")
    assert main(["train", "--resume", str(tmp_path / "run"), "--task", "default",
                 "--zmp-feedback", "1", "--physics-dt", "0.0002"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0
    for flag in ("--task", "--zmp-feedback", "--physics-dt"):
        assert flag in err


def test_resume_takes_the_run_settings_and_a_new_total(tmp_path):
    """Without such options (the README's --backend dart is the run's own) a resume keeps the
    saved configuration, with --episodes as the new total."""
    from hoapstack.cli import build_parser
    from hoapstack.commands.train import _configs

    saved = _saved_run(tmp_path / "run")
    args = build_parser().parse_args(["train", "--backend", "dart", "--resume",
                                      str(tmp_path / "run"), "--episodes", "25"])
    [(config, folder, resume)] = _configs(args, tmp_path / "run")
    assert resume and folder == tmp_path / "run"
    assert config.episodes == 25 and config.seed == 3 and config.env == saved.env


def test_resume_keeps_the_runs_backend_unless_another_is_given(tmp_path, capsys):
    """A run on another backend resumes on it when --backend is not given; a different
    --backend is refused, naming both."""
    import pickle
    from dataclasses import replace

    from hoapstack.cli import build_parser
    from hoapstack.commands.train import _configs
    from hoapstack.learning.train import CHECKPOINT

    saved = _saved_run(tmp_path / "run")
    other = replace(saved, env=replace(saved.env, backend="mock"))
    with open(tmp_path / "run" / CHECKPOINT, "wb") as fh:
        pickle.dump({"config": other}, fh)
    args = build_parser().parse_args(["train", "--resume", str(tmp_path / "run")])
    [(config, _, _)] = _configs(args, tmp_path / "run")
    assert config.env.backend == "mock"
    assert main(["train", "--resume", str(tmp_path / "run"), "--backend", "dart"]) == 2
    assert "--backend dart (the run's: mock)" in capsys.readouterr().err
