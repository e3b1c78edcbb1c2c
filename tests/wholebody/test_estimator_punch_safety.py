"""Flat-feet CoM estimate, the punch trajectory (reached by the IK), and the safety monitor."""

from __future__ import annotations

import numpy as np
import pytest

from hoapstack.hal.types import Health
from hoapstack.wholebody.estimator import FlatFeetEstimator
from hoapstack.wholebody.ik.com_ik import ComIk
from hoapstack.wholebody.punch import PunchParams, PunchTrajectory
from hoapstack.wholebody.safety import SafetyLimits, SafetyMonitor


def test_flat_feet_estimate_matches_the_standing_base(model, crouched):
    """With the soles flat, the kinematic torso placement and CoM equal standing_base's."""
    est = FlatFeetEstimator(model)
    est.start(crouched)
    est.update(crouched, np.zeros_like(crouched))
    base = model.standing_base(crouched)
    assert np.allclose(est.R_wb, base.rotation, atol=1e-9)
    assert np.allclose(est.p_wb, base.translation, atol=1e-9)
    assert np.allclose(est.com, model.com(crouched, base), atol=1e-9)


def test_com_velocity_is_the_derivative_of_the_estimate(model, crouched):
    """The estimated CoM velocity equals the finite difference of the estimated CoM."""
    est = FlatFeetEstimator(model)
    est.start(crouched)
    dq = np.random.default_rng(0).normal(0, 0.3, len(crouched))
    h = 1e-6
    est.update(crouched + h * dq, dq)
    c_p = est.com.copy()
    est.update(crouched - h * dq, dq)
    c_m = est.com.copy()
    est.update(crouched, dq)
    assert np.allclose((c_p - c_m) / (2 * h), est.com_velocity, atol=1e-6)


def test_punch_trajectory_shape(model, crouched):
    """Held, raised by min-jerk to the pre-punch point, then x = p sin(2 pi f (t - t_a)) + q."""
    P = PunchParams()
    start = model.frame_position("r_fist", crouched)
    tr = PunchTrajectory(start, P)
    assert np.allclose(tr.at(0.1)[0], start)
    assert np.allclose(tr.at(P.t_raise + P.raise_duration)[0], P.pre_punch)
    t = P.t_a + 0.1
    x, v = tr.at(t)
    w = 2 * np.pi * P.frequency
    assert x[0] == pytest.approx(P.p * np.sin(w * 0.1) + P.q)
    assert v[0] == pytest.approx(P.p * w * np.cos(w * 0.1))
    assert np.allclose(x[1:], P.pre_punch[1:])
    ts = np.arange(0, 3.0, 0.001)  # continuous (no jumps for the servos)
    xs = np.array([tr.at(s)[0] for s in ts])
    assert np.abs(np.diff(xs, axis=0)).max() < 0.002


def test_punch_is_reachable_with_the_com_still(model, crouched):
    """Integrating the IK along the punch: the fist tracks within 5 mm while the CoM holds."""
    ik = ComIk(model)
    ik.hold_feet(crouched)
    P = PunchParams()
    ik.kin.update(crouched)
    tr = PunchTrajectory(ik.kin.fist.copy(), P)
    q = crouched.copy()
    com0 = (ik.kin.com - ik.kin.sole_pos[0]).copy()
    worst = 0.0
    for i in range(int((P.t_a + 0.4) / 0.001)):
        target, vel = tr.at(i * 0.001)
        ik.kin.update(q)
        qd, _ = ik.solve(q, np.zeros(3), vel + 30.0 * (target - ik.kin.fist))
        q += qd * 0.001
        worst = max(worst, float(np.linalg.norm(ik.kin.fist - target)))
    assert worst < 0.005
    ik.kin.update(q)
    assert np.allclose(ik.kin.com - ik.kin.sole_pos[0], com0, atol=1e-4)
    assert q.max() <= model.upper.max() and np.all(model.within_limits(q))


@pytest.mark.parametrize("kwargs,needle", [
    (dict(health=Health.ESTOP), "ESTOP"),
    (dict(force_total=5.0), "feet leaving"),
    (dict(zmp_margin=0.0005), "ZMP margin"),
    (dict(com_error=0.05), "CoM error"),
])
def test_safety_trips_and_latches(kwargs, needle):
    """Each condition trips the monitor (after its persistence), says why, and latches."""
    mon = SafetyMonitor(SafetyLimits(persistence=3, margin_persistence=3), weight=70.0)
    base = dict(health=Health.OK, force_total=70.0, zmp_margin=0.02, com_error=0.0)
    args = {**base, **kwargs}
    trips = [mon.check(i * 0.001, **args) for i in range(3)]
    assert trips[-1] and needle in mon.reason
    assert mon.check(0.01, **base)  # latched
    mon.reset()
    assert not mon.check(0.02, **base)


def test_safety_ignores_a_single_spike():
    """One bad sample below the persistence does not trip it."""
    mon = SafetyMonitor(SafetyLimits(persistence=3, margin_persistence=3), weight=70.0)
    ok = dict(health=Health.OK, force_total=70.0, zmp_margin=0.02, com_error=0.0)
    mon.check(0.0, **{**ok, "zmp_margin": -0.01})
    assert not mon.check(0.001, **ok)
