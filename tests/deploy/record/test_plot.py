"""`hoapstack log plot` draws the controller's series only where a controller ran."""

from __future__ import annotations

import numpy as np
import pytest

from hoapstack.deploy.record.layout import _NO_CONTROL
from hoapstack.deploy.record.logs.export import load_arrays
from hoapstack.deploy.record.logs.plot import controller_series, plot
from hoapstack.deploy.record.recorder import Recorder, RecorderConfig

pytestmark = pytest.mark.timeout(60)

BEFORE, AFTER = 150, 250  # ticks before the controller starts, ticks with it


def _control(k: int) -> tuple:
    """A controller's internals (the recorder's layout) with a CoM estimate at 0.26 m."""
    c = list(_NO_CONTROL)
    c[0], c[3] = 0.02, 1  # ZMP margin [m], controlled: a tick
    c[5] = np.array([0.003 + 1e-5 * k, 0.0, 0.26])  # CoM estimate
    c[7] = np.array([0.003, 0.0])  # CoM reference
    return tuple(c)


def test_the_estimate_is_not_drawn_before_the_controller_starts(tmp_path, model, mock_ticks):
    """Ticks recorded before the controller's first one (zeros in the file) become NaN, the
    ticks after keep their values, and the figures skip the ticks without a controller."""
    path = tmp_path / "late.mcap"
    with Recorder(path, model, RecorderConfig(tf_rate=0)) as rec:
        for k, (frame, cmd, applied) in enumerate(mock_ticks(BEFORE + AFTER)):
            rec.tick(frame, cmd, applied, None if k < BEFORE else _control(k))
            rec.wait_for_writer()
    a = load_arrays(path)
    c = controller_series(a)
    assert np.isnan(c["control.com"][:BEFORE]).all()
    assert np.isnan(c["control.com_desired"][:BEFORE]).all()
    np.testing.assert_array_equal(c["control.com"][BEFORE:], a["control.com"][BEFORE:])
    assert not np.isnan(c["control.com"][BEFORE:]).any()
    out = plot(path, tmp_path / "late.png")
    assert (tmp_path / "late.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert out["controller_from_s"] == pytest.approx(BEFORE * 1e-3)
    assert out["zmp_min_margin_m"] == pytest.approx(0.02)  # not the zeros before the start
