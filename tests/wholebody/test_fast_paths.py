"""The 1 kHz shortcuts agree with the plain computations they replace."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from hoapstack.wholebody.com_ik import ComIk
from hoapstack.wholebody.damped import damped_inverse, damped_inverse3
from hoapstack.wholebody.kinematics import log3


def test_closed_form_3x3_damped_inverse_matches_lu():
    """The closed-form 3x3 damped inverse equals numpy's LU path, damped or not."""
    rng = np.random.default_rng(3)
    for scale in (1.0, 1e-2, 3e-5, 1e-9):  # undamped, near the threshold, damped, singular-ish
        for _ in range(50):
            M = rng.normal(size=(3, 2 if scale < 1e-8 else 3))
            B = scale * (M @ M.T)
            inv3, s3 = damped_inverse3(B.tolist(), 1e-4, 1e-4)
            inv, s = damped_inverse(B.copy(), 1e-4, 1e-4)
            assert np.isclose(s3, s, rtol=1e-6, atol=1e-300)
            tol = 1e-9 * np.abs(inv).max()
            assert np.allclose(np.reshape(inv3, (3, 3)), inv, rtol=1e-6, atol=tol)


def test_log3_matches_pinocchio():
    """The float log map equals pin.log3 from 1e-9 rad to near pi (pinocchio past 90 deg)."""
    rng = np.random.default_rng(4)
    for angle in (1e-9, 1e-6, 1e-4, 0.01, 0.5, 1.5, 2.0, 3.1):
        for _ in range(50):
            axis = rng.normal(size=3)
            w = angle * axis / np.linalg.norm(axis)
            R = pin.exp3(w)
            assert np.allclose(log3(R.tolist()), pin.log3(R), rtol=0, atol=1e-12)


def test_quiet_tick_test_never_hides_a_speed_or_limit_case(model, crouched):
    """Whenever the one-pass check says 'quiet', speed fitting and limit locking change nothing;
    one joint over its speed, or stepping into its limit band, is never called quiet."""
    ik = ComIk(model)
    rng = np.random.default_rng(5)
    quiet = 0
    for _ in range(2000):
        q = np.clip(crouched + rng.normal(scale=0.05, size=len(crouched)), model.lower,
                    model.upper)
        qd = rng.normal(scale=1.0, size=len(q))
        ik._q1 = rng.normal(scale=0.5, size=len(q))  # a primary part: speed fitting may act
        if ik._inside(q, qd):
            quiet += 1
            assert np.array_equal(ik._fit_speed(qd), qd) and ik._outward(q, qd) is None
    assert 100 < quiet < 1900  # both branches exercised
    q, qd = crouched.copy(), np.zeros_like(crouched)
    assert ik._inside(q, qd)
    for i in range(len(q)):
        fast = qd.copy()
        fast[i] = 1.01 * ik.vmax[i]
        assert not ik._inside(q, fast)
        near = q.copy()
        near[i] = ik.hi[i] - 1e-4  # 0.1 mrad before the limit band, moving out at 0.2 rad/s
        out = qd.copy()
        out[i] = 0.2
        assert not ik._inside(near, out)
