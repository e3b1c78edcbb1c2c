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
