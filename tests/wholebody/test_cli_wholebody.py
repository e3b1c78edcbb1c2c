"""The wholebody CLI: sim --controller wholebody, its log, plot, bench controller."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hoapstack.cli import main
from hoapstack.runtime.scenario import LogError, load_log

KEYS = ("fell", "com_rms_error_m", "com_max_error_m", "zmp_min_margin_m", "ticks", "clamp_count")


def test_sim_json_log_and_plot(tmp_path, capsys):
    """sim prints one JSON object with the issue's keys; its log reads back and plots to a PNG."""
    log, png = tmp_path / "run.npz", tmp_path / "run.png"
    rc = main(["sim", "--controller", "wholebody", "--duration", "0.4", "--com-ref",
               "step:0.005:0.1", "--push", "0.2", "--push-at", "0.2", "--log", str(log), "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    for key in KEYS:
        assert key in out
    assert out["ticks"] == 400 and out["fell"] is False
    data = load_log(log)
    assert len(data["t"]) == 400 and data["polygon"].shape[1] == 2
    assert data["meta"]["summary"]["com_rms_error_m"] == pytest.approx(out["com_rms_error_m"])
    assert np.isfinite(data["com_true"]).all()
    assert main(["plot", str(log), "-o", str(png), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["png"] == str(png)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_punch_reports_ball_momentum(capsys):
    """--punch adds ball_momentum to the JSON (before the punch starts it is still zero)."""
    assert main(["sim", "--controller", "wholebody", "--duration", "0.2", "--punch",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["ball_momentum"] == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("argv,needle", [
    (["--com-ref", "sine:0.5:1"], "amplitude"),
    (["--com-ref", "wiggle"], "expected hold"),
    (["--push", "-1"], "must be a finite number > 0"),
    (["--push-dir", "z"], "invalid choice"),
])
def test_bad_options_fail_in_one_line(argv, needle, capsys):
    """Bad wholebody options end in a one-line error naming the problem and a non-zero exit."""
    rc = main(["sim", "--controller", "wholebody", "--duration", "0.1", *argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc != 0 and needle in err[-1]


def test_log_only_with_wholebody(tmp_path, capsys):
    """--log with the joint-hold controller is refused before running."""
    assert main(["sim", "--duration", "0.1", "--log", str(tmp_path / "x.npz")]) != 0
    assert "--log needs --controller wholebody" in capsys.readouterr().err


def test_bad_logs_are_rejected(tmp_path):
    """A missing, non-npz or incomplete log raises LogError naming the file."""
    with pytest.raises(LogError, match="not found"):
        load_log(tmp_path / "none.npz")
    bad = tmp_path / "bad.npz"
    bad.write_text("not a zip")
    with pytest.raises(LogError, match="not a run log"):
        load_log(bad)
    partial = tmp_path / "partial.npz"
    np.savez(partial, t=np.zeros(3))
    with pytest.raises(LogError, match="lacks"):
        load_log(partial)


def test_bench_controller_prints_figures(capsys):
    """bench controller prints tick_us_p50 and tick_us_p99 (figures, not asserted)."""
    assert main(["bench", "controller", "--ticks", "50", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["tick_us_p50"] > 0 and out["tick_us_p99"] >= out["tick_us_p50"]


def test_sim_says_when_the_servos_chatter(capsys):
    """An explicit servo past its stability bound (1 ms step): the robot stands, and sim
    says that the safety monitor tripped on chatter."""
    assert main(["sim", "--controller", "wholebody", "--duration", "0.3",
                 "--physics-dt", "0.001"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("stood for 0.300 s")
    assert "controller safety trip: joint chatter" in out
