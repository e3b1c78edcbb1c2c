"""The CoM model-error estimate (measured ZMP against the modelled CoM in quiet stance)
recovers a CoM bias injected into the simulated robot, and reads ~0 on the nominal one."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hoapstack.cli import main
from hoapstack.model import Hoap2Model
from hoapstack.wholebody.com_bias import ComBiasEstimate

SHIFT = 2.46 / Hoap2Model().total_mass * 10.0  # [mm] a 1 cm torso-CoM error, whole body


def _bias(capsys, preset: str) -> np.ndarray:
    assert main(["sim", "--controller", "wholebody", "--plant-error", preset,
                 "--duration", "1.0", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["fell"] is False and out["com_bias_samples"] >= 500
    return np.array(out["com_bias_mm"])


@pytest.mark.parametrize("preset, expected", [
    ("nominal", (0.0, 0.0)),
    ("body_com_x_plus_1cm", (SHIFT, 0.0)),
    ("body_com_y_minus_1cm", (0.0, -SHIFT)),
])
def test_a_known_com_bias_is_recovered_within_2mm(capsys, preset, expected):
    np.testing.assert_allclose(_bias(capsys, preset), expected, atol=2.0)


def test_moving_ticks_are_left_out_and_too_few_give_no_estimate():
    est = ComBiasEstimate(max_speed=0.002, min_samples=3)
    for _ in range(5):
        est.see(np.array([0.01, 0.0]), np.zeros(3), np.array([0.01, 0.0, 0.0]))  # moving
    assert est.samples == 0 and est.bias is None
    for d in (0.001, 0.003, 0.002):
        est.see(np.array([d, 0.0]), np.zeros(3), np.zeros(3))
    np.testing.assert_allclose(est.bias, [0.002, 0.0])
    np.testing.assert_allclose(est.spread, [np.std([0.001, 0.003, 0.002]), 0.0], atol=1e-12)
