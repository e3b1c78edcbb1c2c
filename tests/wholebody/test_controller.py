"""The controller on synthetic frames (no simulator): time from stamps, holds, bad data."""

from __future__ import annotations

import numpy as np
import pytest

from hoapstack.hal.types import Health, SensorFrame
from hoapstack.wholebody.controller import Controller, ControllerConfig
from hoapstack.wholebody.punch import PunchParams, PunchTrajectory

WEIGHT = 7.16 * 9.81


def frame(t, q, forces=None, health=Health.OK):
    f = np.full(8, WEIGHT / 8) if forces is None else forces
    return SensorFrame(t, q, np.zeros_like(q), f, np.zeros(3), np.array([0, 0, 9.81]), health)


def test_time_comes_from_the_frame_stamps(model, crouched):
    """Controller time is the stamp minus the first stamp; the punch follows it, not the clock."""
    c = Controller(model, ControllerConfig(punch=PunchParams(t_raise=0.0, raise_duration=0.05)))
    t0 = 1234.5  # a hardware monotonic clock does not start at 0
    for k in range(40):
        c.tick(frame(t0 + 0.001 * k, crouched))
    assert c.state.t == pytest.approx(0.039, abs=1e-9)
    c.ik.kin.update(crouched)
    expected, _ = PunchTrajectory(c.start.fist, c.config.punch).at(0.039)
    assert np.allclose(c.state.fist_target, expected)
    assert c.irregular_ticks == 0
    c.tick(frame(t0 + 0.045, crouched))  # five periods later: counted, time still from stamp
    assert c.irregular_ticks == 1 and c.state.t == pytest.approx(0.045)


def test_estop_bit_trips_to_a_hold(model, crouched):
    """An ESTOP health bit trips the monitor; the command then repeats the last target exactly."""
    c = Controller(model)
    for k in range(5):
        last = c.tick(frame(0.001 * k, crouched))
    held = c.tick(frame(0.005, crouched, health=Health.ESTOP))
    assert "ESTOP" in c.tripped
    assert np.array_equal(held.q_target, c.q_target) and not held.dq_ff.any()
    assert np.allclose(held.q_target, last.q_target, atol=1e-4)
    again = c.tick(frame(0.006, crouched))  # latched, even with a healthy frame
    assert np.array_equal(again.q_target, held.q_target)


def test_non_finite_sole_force_trips(model, crouched):
    """A NaN sole force trips the monitor instead of reaching the control laws."""
    c = Controller(model)
    c.tick(frame(0.0, crouched))
    bad = np.full(8, WEIGHT / 8)
    bad[3] = np.nan
    cmd = c.tick(frame(0.001, crouched, bad))
    assert c.tripped == "non-finite sensor data"
    assert np.all(np.isfinite(cmd.q_target))


def test_unloaded_soles_trip_after_persistence(model, crouched):
    """Soles carrying almost nothing for 10 ticks (the feet leaving the ground) trip it."""
    c = Controller(model)
    c.tick(frame(0.0, crouched))
    light = np.full(8, 0.5)
    for k in range(1, 10):
        c.tick(frame(0.001 * k, crouched, light))
    assert c.tripped is None
    c.tick(frame(0.010, crouched, light))
    assert c.tripped is not None and "feet leaving" in c.tripped
