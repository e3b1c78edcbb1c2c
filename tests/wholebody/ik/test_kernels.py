"""The compiled kernels of the IK solve against their plain numpy references (1e-12)."""

from __future__ import annotations

import numpy as np
import pytest

from hoapstack.wholebody.ik import damped, kernels


def _close(actual: np.ndarray, expected: np.ndarray) -> bool:
    """Equal to 1e-12 of the reference's largest element (the kernels reorder nothing but
    LAPACK's inverse may round differently from numpy's)."""
    return bool(np.allclose(actual, expected, rtol=0.0, atol=1e-12 * np.abs(expected).max()))


def _reference_solve(J, r, w, J_a, w_a, v_fist, eps2, lam2_max):
    """q'_1 + N k of the com_ik docstring in plain numpy, with damped.damped_inverse."""
    JW = J * w
    A_inv, s = damped.damped_inverse(JW @ J.T, eps2, lam2_max)
    J_pinv = JW.T @ A_inv
    q1 = J_pinv @ r
    N = np.eye(J.shape[1]) - J_pinv @ J
    J_hat = J_a @ N
    JhW = J_hat * w_a
    B_inv, _ = damped.damped_inverse(JhW @ J_hat.T, eps2, lam2_max)
    k = JhW.T @ (B_inv @ (v_fist - J_a @ q1))
    return J_pinv, q1, s, q1 + N @ k


@pytest.mark.parametrize("n", [3, 12])
def test_damped_inverse_kernel_is_the_numpy_one(n):
    """Same inverse and eigenvalue estimate, damped and undamped, as damped.damped_inverse
    (matrices conditioned like the IK's, so that both inverses are good to 1e-12)."""
    rng = np.random.default_rng(5)
    eps2, lam2_max = 1e-4, 1e-4
    for scale in (1.0, 1e-2, 3e-5, 1e-9):
        for _ in range(20):
            M = rng.normal(size=(n, n - 1 if scale < 1e-8 else 2 * n))
            A = scale * (M @ M.T)
            before = A.copy()
            A_inv, s = kernels.damped_inverse(A, eps2, lam2_max)
            ref_inv, ref_s = damped.damped_inverse(A, eps2, lam2_max)
            assert np.array_equal(A, before)
            assert _close(A_inv, ref_inv)
            # lambda^2 = lambda_max^2 (1 - s / eps^2) agrees to 1e-12 of lambda_max^2
            assert s == pytest.approx(ref_s, rel=1e-12, abs=1e-12 * eps2)


def test_solve_kernels_are_the_numpy_formulas():
    """J^#, q'_1, s and q'_1 + N k of the kernels equal the numpy formulas, including
    locked joints (inverse weight 0) and a damped (near-singular) primary task."""
    rng = np.random.default_rng(7)
    eps2, lam2_max = 1e-4, 1e-4
    for trial in range(30):
        J = rng.normal(size=(12, 21)) * (1e-3 if trial % 3 == 0 else 1.0)
        r, J_a, v_fist = rng.normal(size=12), rng.normal(size=(3, 21)), rng.normal(size=3)
        w, w_a = rng.uniform(0.01, 1.0, 21), rng.uniform(0.3, 1.0, 21)
        if trial % 2:
            locked = rng.random(21) < 0.2
            w[locked], w_a[locked] = 0.0, 0.0
        J_pinv, q1, s = kernels.primary_solve(J, r, w, eps2, lam2_max)
        qd = kernels.null_space_solve(J, J_pinv, q1, J_a, w_a, v_fist, eps2, lam2_max)
        ref_pinv, ref_q1, ref_s, ref_qd = _reference_solve(J, r, w, J_a, w_a, v_fist,
                                                           eps2, lam2_max)
        assert _close(J_pinv, ref_pinv)
        assert _close(q1, ref_q1)
        assert s == pytest.approx(ref_s, rel=1e-12)
        assert _close(qd, ref_qd)


def test_warm_up_compiles_the_ik_signatures():
    """After warm_up the kernels have the float64 C-contiguous signatures the IK uses, so
    the first tick compiles nothing."""
    J, J_a = np.zeros((12, 21)), np.zeros((3, 21))
    kernels.warm_up(J, np.zeros(12), np.ones(21), J_a, np.ones(21))
    assert kernels.primary_solve.signatures and kernels.null_space_solve.signatures
    n_sigs = (len(kernels.primary_solve.signatures), len(kernels.null_space_solve.signatures))
    J_pinv, q1, _ = kernels.primary_solve(J, np.zeros(12), np.ones(21), 1e-4, 1e-4)
    kernels.null_space_solve(J, J_pinv, q1, J_a, np.ones(21), np.zeros(3), 1e-4, 1e-4)
    assert (len(kernels.primary_solve.signatures),
            len(kernels.null_space_solve.signatures)) == n_sigs
