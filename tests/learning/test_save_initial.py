"""The initial policy as a learned file of its own (the toy car's baseline, docs/toy_car.md)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hoapstack.learning.evaluate import save_initial
from hoapstack.learning.export import load_learned

LEARNED = Path(__file__).resolve().parents[2] / "examples" / "learned.npz"


@pytest.mark.skipif(not LEARNED.is_file(), reason="no examples/learned.npz")
def test_the_initial_file_holds_the_com_still_on_the_learned_task(tmp_path):
    """theta = 0 on the learned task: every command zero, and its recorded nominal run keeps
    the CoM where it started (within 2 mm: the punch's arm swing moves it a little) while the
    learned run moves it by centimetres."""
    learned = load_learned(LEARNED)
    init = load_learned(save_initial(LEARNED, tmp_path / "initial.npz"))
    assert init.task == learned.task and not init.theta.any()
    assert init.nominal_command is not None and not init.nominal_command.any()
    assert init.nominal_command.shape == init.nominal_t.shape
    x = init.nominal_com[:, 0] - init.nominal_com[0, 0]
    assert np.abs(x).max() < 0.002
    assert np.ptp(learned.nominal_com[:, 0]) > 0.02
    assert init.meta["algo"] == "initial" and init.meta["momentum_nominal"] > 0.0
