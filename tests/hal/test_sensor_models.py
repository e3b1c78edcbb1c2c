"""The engine-independent sensor models: the FSR split of a foot wrench, the IMU."""

from __future__ import annotations

import numpy as np
import pytest

from hoapstack.hal.sensor_models import Imu, SoleForceSplit
from hoapstack.model import Hoap2Model


@pytest.fixture(scope="module")
def split():
    return SoleForceSplit.from_model(Hoap2Model())


def _rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_split_keeps_the_force_and_its_centre_of_pressure(split):
    """Bilinear weights: the corner forces add up to F and their centre is the CoP (1e-12)."""
    rng = np.random.default_rng(0)
    corners = split.corners[0][:, :2]
    for _ in range(20):
        F = rng.uniform(1.0, 50.0)
        p = rng.uniform(corners.min(axis=0), corners.max(axis=0))
        f = np.array(split.split(F, *p))
        assert f.sum() == pytest.approx(F, abs=1e-12)
        np.testing.assert_allclose(f @ corners / F, p, atol=1e-12)


def test_wrench_moment_moves_the_centre_of_pressure(split):
    """A normal force F with moment n at the sole centre puts the CoP at o + (-n_y, n_x) / F,
    in the foot frame of a yawed foot."""
    R = [_rot_z(0.3), _rot_z(-0.2)]
    F, n_foot = 30.0, np.array([0.2, -0.1, 0.0])  # foot axes [N m]
    wrenches = np.array([np.concatenate([Rk @ n_foot, Rk @ [0.0, 0.0, F]]) for Rk in R])
    forces, contact = split.from_wrenches(R, wrenches)
    assert contact == (True, True)
    assert not forces.flags.writeable
    for k in range(2):
        f = forces[4 * k:4 * k + 4]
        cop = f @ split.corners[k][:, :2] / f.sum()
        expected = split.centres[k][:2] + np.array([-n_foot[1], n_foot[0]]) / F
        np.testing.assert_allclose(cop, expected, atol=1e-12)


def test_unloaded_foot_reads_zero(split):
    """A foot pulled up (F <= 0) is out of contact and all four of its sensors read 0."""
    wrenches = np.array([[0, 0, 0, 0, 0, -5.0], [0, 0, 0, 0, 0, 10.0]])
    forces, contact = split.from_wrenches([np.eye(3), np.eye(3)], wrenches)
    assert contact == (False, True)
    assert (forces[:4] == 0).all() and forces[4:].sum() == pytest.approx(10.0)


def test_bad_layout_is_a_clear_error():
    with pytest.raises(ValueError, match=r"\(2, 4, 3\)"):
        SoleForceSplit(np.zeros((2, 3, 3)), np.zeros((2, 3)))


def test_imu_at_rest_reads_plus_g_and_no_rate():
    imu = Imu(np.eye(4), dt=1e-3)
    for _ in range(3):
        imu.update(np.eye(3), np.zeros(3), np.zeros(3))
    np.testing.assert_allclose(imu.accel, [0.0, 0.0, 9.81])
    np.testing.assert_allclose(imu.gyro, 0.0)


def test_imu_reads_the_mean_acceleration_of_its_point_in_its_axes():
    """Specific force R^T (a - g) with a = dv/dt of the IMU point, v = v_o + w x (R r)."""
    placement = np.eye(4)
    placement[:3, 3] = [0.0, 0.1, 0.0]
    imu = Imu(placement, dt=1e-3)
    R = _rot_z(0.5)
    w = np.array([0.0, 0.0, 2.0])
    imu.update(R, w, np.zeros(3))
    imu.update(R, w, np.array([0.001, 0.0, 0.0]))  # the origin sped up by 1 m/s^2 along x
    np.testing.assert_allclose(imu.accel, R.T @ np.array([1.0, 0.0, 9.81]), atol=1e-12)
    np.testing.assert_allclose(imu.gyro, R.T @ w)
