"""The host's decoding of STATE reports: clock unwrap, velocities, duplicates, raw units."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hoapstack.hal.serial.state import DeviceState
from hoapstack.hal.wire import protocol as P


def _report(calibration, t_us: int, ack: int, q: np.ndarray) -> P.StateReport:
    counts = tuple(int(c) for c in calibration.to_counts(q))
    return P.StateReport(t_us & 0xFFFFFFFF, 1, ack, counts, (981,) * 8, (10, -20, 0), (0, 0, 9810))


def test_clock_unwraps_and_velocity_uses_device_stamps(calibration):
    """Across the u32 wrap of the device clock time keeps rising and dq = dq/dt of its stamps."""
    dev = DeviceState(calibration)
    t0 = 2**32 - 1500  # 1.5 ms before the wrap [us]
    q = np.zeros(21)
    for k in range(4):
        assert dev.take(_report(calibration, t0 + 1000 * k, k, q + 0.002 * k))
    assert dev.t == pytest.approx((t0 + 3000) * 1e-6)
    assert np.allclose(dev.dq, 2.0, atol=calibration.resolution_rad / 1e-3)


def test_duplicate_report_is_ignored(calibration):
    """A second report answering the same command changes nothing."""
    dev = DeviceState(calibration)
    dev.take(_report(calibration, 1000, 7, np.zeros(21)))
    assert not dev.take(_report(calibration, 2000, 7, np.full(21, 0.1)))
    assert dev.t == pytest.approx(0.001) and np.allclose(dev.q, 0.0)


def test_raw_sensor_units(calibration):
    """Raw forces, gyro and accel scale by their documented least significant bits."""
    dev = DeviceState(calibration)
    dev.take(_report(calibration, 1000, 1, np.zeros(21)))
    forces, gyro, accel = dev.sensors()
    assert forces == pytest.approx(np.full(8, 9.81))
    assert gyro == pytest.approx([0.01, -0.02, 0.0]) and accel == pytest.approx([0, 0, 9.81])
    assert math.isclose(dev.status, P.Status.SERVO_ON)
