"""Damped inverse of the small symmetric PSD matrices of the CoM IK.

Both tasks of :mod:`.com_ik` need (A + lambda^2 I)^-1 of A = J W^-1 J^T
(12 x 12 for the feet/CoM task, 3 x 3 for the fist task in the null space),
with Nakamura's damping

.. math::

    \\lambda^2 = \\lambda_{max}^2\\,(1 - s / \\epsilon^2) \\quad (s < \\epsilon^2),
    \\qquad \\lambda^2 = 0 \\quad (s \\ge \\epsilon^2), \\qquad
    s = 1 / \\lVert A^{-1} \\rVert_F

where s, a lower bound on the smallest eigenvalue of A within a factor sqrt(n),
replaces an eigen-decomposition. The explicit inverse is needed anyway: its
Frobenius norm gives s, and the pseudo-inverse J^# = W^-1 J^T A^-1 is used as
a matrix. This numpy function is the reference; the controller's tick runs the
same lines compiled (:func:`hoapstack.wholebody.ik.kernels.damped_inverse`).
"""

from __future__ import annotations

import math

import numpy as np

# Added to the diagonal before every inversion, so that A is never exactly singular
# (a locked task or straight legs give a rank-deficient A; LAPACK would raise).
TINY = 1e-12


def damped_inverse(A: np.ndarray, eps2: float, lam2_max: float) -> tuple[np.ndarray, float]:
    """(A + lambda^2 I)^-1 of a symmetric PSD n x n matrix, damped as in the module docstring.

    Args:
        A: the matrix J W^-1 J^T, (n, n); not modified.
        eps2: eps^2, the eigenvalue below which the damping starts.
        lam2_max: lambda_max^2, the damping at s = 0.

    Returns:
        the inverse, (n, n), and the estimate s of the smallest eigenvalue of A.
    """
    I = np.eye(len(A))  # noqa: E741 - the identity, as in the equations
    A = A + TINY * I
    A_inv = np.linalg.inv(A)
    norm = math.sqrt(np.vdot(A_inv, A_inv))  # ||A^-1||_F
    s = 1.0 / norm if 0.0 < norm < math.inf else 0.0
    if s < eps2:
        lam2 = lam2_max * (1.0 - s / eps2)
        A_inv = np.linalg.inv(A + (lam2 + TINY) * I)  # TINY again: lambda_max = 0 stays regular
    return A_inv, s
