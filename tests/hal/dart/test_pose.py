"""The ground truth's torso quaternion (compiled) against pinocchio's (Eigen's)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from hoapstack.hal.dart.backend import DartBackend
from hoapstack.hal.dart.state.pose import base_pose


def test_base_pose_is_pinocchios_quaternion():
    """To 1 ulp-ish (4e-16) over random rotations, every branch (angles up to pi, where
    the trace is negative), with the position first."""
    rng = np.random.default_rng(2)
    for k in range(2000):
        axis = rng.normal(size=3)
        angle = np.pi - 1e-6 if k % 4 == 0 else rng.uniform(0.0, np.pi)
        R = np.asfortranarray(pin.exp3(angle * axis / np.linalg.norm(axis)))
        p = rng.normal(size=3)
        out = base_pose(p, R)
        assert np.array_equal(out[:3], p)
        assert np.allclose(out[3:], pin.Quaternion(R).coeffs(), rtol=0, atol=4e-16)


def test_the_truth_reports_the_torsos_quaternion():
    """DART's torso rotation and the truth's quaternion describe the same rotation."""
    b = DartBackend()
    b.configure()
    try:
        pose = b.truth().base_pose
        R = b.simulation.readings.rotation
        assert np.allclose(pin.Quaternion(pose[3:]).toRotationMatrix(), R, atol=1e-12)
        assert abs(np.linalg.norm(pose[3:]) - 1.0) < 1e-12
    finally:
        b.close()
