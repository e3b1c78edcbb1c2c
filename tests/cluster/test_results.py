"""hoapstack results' arithmetic: moving averages, the plateau, the 95 % interval, the CoM at
the impact; each against a case whose answer is known by hand."""

from __future__ import annotations

import numpy as np
import pytest

from hoapstack.cluster.results import Spread, moving_average, plateau_episode
from hoapstack.constants import TICK
from hoapstack.learning.evaluate import impact_figures


def test_moving_average_is_the_mean_of_the_last_window_values():
    v = np.arange(1.0, 8.0)
    ma = moving_average(v, window=3)
    assert ma.tolist() == pytest.approx([1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0])


def test_plateau_is_the_first_episode_at_90_percent_of_the_final_average():
    ramp = np.minimum(np.arange(1, 201) / 100.0, 1.0)  # rises to 1 at episode 100, then flat
    ep = plateau_episode([ramp, ramp], planned=200)
    final = moving_average(ramp)[-1]
    assert moving_average(ramp)[ep - 1] >= 0.9 * final > moving_average(ramp)[ep - 2]


def test_no_plateau_before_every_run_reaches_the_planned_episodes():
    assert plateau_episode([np.ones(150), np.ones(200)], planned=200) is None


def test_spread_is_mean_std_and_the_student_t_interval():
    s = Spread.of([1.0, 2.0, 3.0, 4.0, 5.0])
    assert (s.n, s.mean, s.std) == (5, 3.0, pytest.approx(np.sqrt(2.5)))
    assert s.low == pytest.approx(3.0 - 2.776 * np.sqrt(2.5) / np.sqrt(5))
    assert Spread.of([]) is None and Spread.of([float("inf")]) is None


def test_impact_figures_of_a_com_that_moves_back_then_forward():
    t = np.arange(0, 3000) * TICK
    x = np.where(t < 1.0, -0.002 * t, -0.002 + 0.02 * (t - 1.0))  # back 2 mm, then 0.02 m/s
    com = np.stack([x, np.zeros_like(x), np.full_like(x, 0.2)], axis=1)
    f = impact_figures({"t": t, "com": com}, impact_t=2.0, t_start=0.0)
    assert f["impact_com_x"] == pytest.approx(0.018, abs=1e-9)
    assert f["impact_com_v"] == pytest.approx(0.02, rel=1e-6)
    assert f["moves_back_first"] is True
    still = impact_figures({"t": t, "com": np.zeros_like(com)}, impact_t=2.0, t_start=0.0)
    assert still["moves_back_first"] is False and still["impact_com_v"] == 0.0
    assert impact_figures({"t": t, "com": com}, None, 0.0)["impact_com_x"] is None
