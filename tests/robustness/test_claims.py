"""Issue 15's claims as slow tests (``python -m pytest -m slow tests/robustness``): the shipped
policy under every plant-error preset, in simulation and through the emulated hardware."""

import importlib.util
from pathlib import Path

import pytest

from hoapstack.robustness.study import robustness

ROOT = Path(__file__).resolve().parents[2]
POLICY = ROOT / "examples" / "learned.npz"


@pytest.mark.slow
@pytest.mark.timeout(3600)
def test_no_fall_and_at_least_twice_the_momentum_under_every_preset():
    """5 runs per preset, starts over +-10 mm: fall rate 0 and ratio >= 2 everywhere."""
    study = robustness(POLICY, runs=5, spread=0.01, workers=2)
    for name, r in study["presets"].items():
        assert r["fell_rate"] == 0.0, name
        assert r["ratio"] >= 2.0, name


@pytest.mark.slow
@pytest.mark.timeout(1800)
@pytest.mark.parametrize("mode", ["feedback", "com-trajectory"])
def test_reality_gap_through_the_emulator_stands_and_ends_held(tmp_path, mode):
    """deploy --backend hoap2 against the emulator's DART plant with reality_gap."""
    spec = importlib.util.spec_from_file_location("robustness_emulator",
                                                  ROOT / "tools" / "robustness_emulator.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    result = tool.one("reality_gap", mode, tmp_path, 0)
    assert result["fell"] is False and result["ended_held"] is True
    assert result["com_bias_mm"] is not None and abs(result["com_bias_mm"][0]) > 1.0
