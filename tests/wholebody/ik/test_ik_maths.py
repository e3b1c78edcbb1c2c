"""The IK's maths against textbook formulas computed independently with plain numpy."""

from __future__ import annotations

import numpy as np
import pytest

from hoapstack.wholebody.ik.com_ik import ComIk
from hoapstack.wholebody.ik.damped import damped_inverse


def _lam2(s: float, eps2: float, lam2_max: float) -> float:
    """Nakamura's damping: lambda^2 = lambda_max^2 (1 - s / eps^2) below eps^2, else 0."""
    return lam2_max * (1.0 - s / eps2) if s < eps2 else 0.0


@pytest.mark.parametrize("n", [3, 12])
def test_damped_inverse_is_the_inverse_of_a_plus_lambda2_i(n):
    """(A + lambda^2 I)^-1 with the rule's lambda, s bounds the smallest eigenvalue within
    sqrt(n); undamped (s >= eps^2) it is the plain inverse; A is left unchanged."""
    rng = np.random.default_rng(3)
    eps2, lam2_max = 1e-4, 1e-4
    damped = 0
    for scale in (1.0, 1e-2, 3e-5, 1e-9):  # undamped, near the threshold, damped, singular-ish
        for _ in range(30):
            M = rng.normal(size=(n, n - 1 if scale < 1e-8 else n))
            A = scale * (M @ M.T)
            before = A.copy()
            A_inv, s = damped_inverse(A, eps2, lam2_max)
            assert np.array_equal(A, before)
            lam_min = np.linalg.eigvalsh(A)[0] + 1e-12  # A gets 1e-12 on its diagonal
            if lam_min > 1e-9:
                assert lam_min / np.sqrt(n) * (1 - 1e-6) <= s <= lam_min * (1 + 1e-6)
            lam2 = _lam2(s, eps2, lam2_max)
            damped += lam2 > 0
            expected = np.linalg.inv(A + lam2 * np.eye(n)) if lam2 > 0 else np.linalg.inv(A)
            assert np.allclose(A_inv, expected, rtol=1e-6, atol=1e-8 * np.abs(expected).max())
    assert 0 < damped < 120  # both branches exercised


def _textbook(J, r, w, J_a, r_a, w_a, eps2, lam2_max):
    """q'_1 + N k with W^-1 J^T (J W^-1 J^T + l^2 I)^-1, written out with plain numpy."""
    W_inv, W_a_inv = np.diag(w), np.diag(w_a)
    A = J @ W_inv @ J.T
    s = 1.0 / np.linalg.norm(np.linalg.inv(A))
    J_pinv = W_inv @ J.T @ np.linalg.inv(A + _lam2(s, eps2, lam2_max) * np.eye(len(A)))
    q1 = J_pinv @ r
    N = np.eye(len(w)) - J_pinv @ J
    J_hat = J_a @ N
    B = J_hat @ W_a_inv @ J_hat.T
    s_a = 1.0 / np.linalg.norm(np.linalg.inv(B))
    J_hat_pinv = W_a_inv @ J_hat.T @ np.linalg.inv(B + _lam2(s_a, eps2, lam2_max) * np.eye(3))
    return q1 + N @ (J_hat_pinv @ (r_a - J_a @ q1)), q1


@pytest.mark.parametrize("straight", [False, True])
def test_ik_solution_is_the_textbook_weighted_pseudo_inverse(model, crouched, straight):
    """The solve equals q'_1 + N k computed from the textbook formulas, crouched (undamped)
    and with nearly straight knees (damped); the primary task is met exactly by q'."""
    q = crouched.copy()
    if straight:
        for leg in "lr":
            for j in ("hip_pitch", "knee", "ankle_pitch"):
                q[model.joint_index(f"{leg}_{j}")] *= 0.01
    ik = ComIk(model)
    ik.hold_feet(q)
    ik.prepare(q)
    rng = np.random.default_rng(7)
    ik.r = rng.normal(scale=0.01, size=12)
    v_fist = np.array([0.05, -0.01, 0.03])
    qd = ik._solve_weighted(ik.W, v_fist)
    expected, q1 = _textbook(ik.J, ik.r, ik.W.com, ik.kin.J_fist, v_fist, ik.W.arm,
                             ik.eps2, ik.lam2_max)
    assert (ik.min_eig < ik.eps2) == straight
    assert np.allclose(qd, expected, rtol=1e-6, atol=1e-9 * np.abs(expected).max())
    assert np.allclose(ik._q1, q1, rtol=1e-6, atol=1e-9 * np.abs(q1).max())
    if not straight:
        assert np.allclose(ik.J @ qd, ik.r, atol=1e-9)


def test_speed_fit_scales_only_the_arm_part(model, crouched):
    """q'_1 + s N k with the largest s in [0, 1] that keeps the joints over their limit
    within it; the primary part q'_1 is never scaled."""
    ik = ComIk(model)
    v_max = ik.bounds.v_max
    rng = np.random.default_rng(5)
    scaled = 0
    for _ in range(300):
        q1 = rng.uniform(-0.5, 0.5, size=len(v_max)) * v_max
        arm = rng.normal(scale=2.0, size=len(v_max))
        ik._q1 = q1
        qd = ik._fit_speed(q1 + arm)
        s = np.linalg.lstsq(arm[:, None], qd - q1, rcond=None)[0][0]
        assert np.allclose(qd, q1 + s * arm, atol=1e-12)
        over = np.abs(q1 + arm) > v_max
        if not over.any():
            assert np.array_equal(qd, q1 + arm)
            continue
        scaled += 1
        assert 0.0 <= s <= 1.0
        assert np.all(np.abs(qd[over]) <= v_max[over] * (1 + 1e-12))
        # the largest such s: one joint that was over sits at its limit
        assert np.isclose(np.abs(qd[over]), v_max[over], rtol=1e-9).any()
    assert scaled > 100
    ik._q1 = None  # no arm task: nothing to scale
    fast = 2.0 * v_max
    assert np.array_equal(ik._fit_speed(fast), fast)


def test_outward_joints_are_those_stepping_into_the_band_moving_out(model, crouched):
    """A joint locks iff q + q' dt leaves [lo, hi] while q' points away from the centre."""
    ik = ComIk(model)
    b = ik.bounds
    rng = np.random.default_rng(6)
    for _ in range(200):
        q = rng.uniform(b.lo - 0.01, b.hi + 0.01)
        qd = rng.normal(scale=2.0, size=len(q))
        nxt = q + qd * ik.dt
        expected = ((nxt > b.hi) & (qd > 0)) | ((nxt < b.lo) & (qd < 0))
        out = ik._outward(q, qd)
        assert np.array_equal(out if out is not None else np.zeros(len(q), bool), expected)
