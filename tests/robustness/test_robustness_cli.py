"""``hoapstack robustness``: every preset's fall rate and momentum ratio, a table and a PNG."""

import json
from pathlib import Path

import pytest

from hoapstack.cli import main

POLICY = Path(__file__).resolve().parents[2] / "examples" / "learned.npz"


@pytest.mark.timeout(600)
def test_the_shipped_policy_stands_and_punches_under_a_torso_com_bias(tmp_path, capsys):
    """The shipped policy under the paper's body-CoM error in the robot (1 run, no spread):
    no fall and at least 2x the initial policy's momentum; the JSON maps presets to figures."""
    png = tmp_path / "rob.png"
    assert main(["robustness", "--policy", str(POLICY), "--plant-errors",
                 "nominal,body_com_x_plus_1cm", "--runs", "1", "--spread", "0",
                 "--png", str(png), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert list(out["presets"]) == ["nominal", "body_com_x_plus_1cm"]
    for r in out["presets"].values():
        assert r["fell_rate"] == 0.0 and r["ratio"] >= 2.0
    nominal, biased = out["presets"]["nominal"], out["presets"]["body_com_x_plus_1cm"]
    assert biased["momentum_initial"] != nominal["momentum_initial"]  # the plant did change
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"


def test_an_unknown_preset_is_one_line_and_nothing_runs(tmp_path, capsys):
    png = tmp_path / "rob.png"
    assert main(["robustness", "--policy", str(POLICY), "--plant-errors", "nominal,heavy",
                 "--png", str(png)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "unknown plant-error preset 'heavy'" in err
    assert not png.exists()
