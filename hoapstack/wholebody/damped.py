"""Damped inverses of the small symmetric PSD matrices of the CoM IK (1 kHz path).

Both tasks of :mod:`.com_ik` need (A + lambda^2 I)^-1 of A = J W^-1 J^T
(12 x 12 for the feet/CoM task, 3 x 3 for the fist task in the null space),
with Nakamura's damping

.. math::

    \\lambda^2 = \\lambda_{max}^2\\,(1 - s / \\epsilon^2) \\quad (s < \\epsilon^2), \\qquad
    s = 1 / \\lVert A^{-1} \\rVert_F

where s, a lower bound on the smallest eigenvalue of A within a factor sqrt(n),
replaces an eigen-decomposition. A gets 1e-12 on its diagonal first, so it is
never exactly singular (no LAPACK warning). The explicit inverse is needed (its
Frobenius norm gives s, and the pseudo-inverse J# = W^-1 J^T A^-1 is used as a
matrix); numpy exposes no triangular solve, so a Cholesky factor would not make
that cheaper. The 3 x 3 case uses the closed form (adjugate over determinant)
in Python floats, which costs less than one numpy call.
"""

from __future__ import annotations

import math

import numpy as np

try:  # numpy's inverse without its Python wrapper (~4 us instead of ~14 us for 12 x 12)
    from numpy.linalg import _umath_linalg

    def _inv(A: np.ndarray) -> np.ndarray:
        return _umath_linalg.inv(A, signature="d->d")
except ImportError:  # pragma: no cover - other numpy layouts
    _inv = np.linalg.inv

_TINY = 1e-12  # added to the diagonal: never exactly singular


def damped_inverse(A: np.ndarray, eps2: float, lam2_max: float, diag: np.ndarray | None = None):
    """(A + lambda^2 I)^-1 of a symmetric PSD n x n matrix, damped as in the module docstring.

    A (C-contiguous) gets 1e-12 added to its diagonal in place; ``diag`` may pass
    a view of that diagonal (a buffer reused every tick).

    Returns:
        the inverse (a new array) and the estimate s of the smallest eigenvalue.
    """
    if diag is None:
        diag = A.reshape(-1)[:: len(A) + 1]  # a view of the diagonal
    diag += _TINY
    inv = _inv(A)
    norm2 = float(np.vdot(inv, inv))  # ||A^-1||_F^2
    s = 1.0 / math.sqrt(norm2) if 0.0 < norm2 < math.inf else 0.0
    if s < eps2:
        diag += lam2_max * (1.0 - s / eps2)
        diag += _TINY  # as before the damping (keeps LAPACK quiet with lambda = 0)
        inv = _inv(A)
    return inv, s


def _inv3(a, b, c, d, e, f, g, h, i):
    """Inverse of [[a, b, c], [d, e, f], [g, h, i]] as 9 floats, row-major, and ||.||_F^2."""
    c00, c01, c02 = e * i - f * h, f * g - d * i, d * h - e * g  # cofactors of row 0
    det = a * c00 + b * c01 + c * c02
    if det == 0.0 or not math.isfinite(det):
        nan = math.nan
        return (nan,) * 9, math.inf
    k = 1.0 / det
    out = (c00 * k, (c * h - b * i) * k, (b * f - c * e) * k,
           c01 * k, (a * i - c * g) * k, (c * d - a * f) * k,
           c02 * k, (b * g - a * h) * k, (a * e - b * d) * k)
    n2 = 0.0
    for x in out:
        n2 += x * x
    return out, n2


def damped_inverse3(B, eps2: float, lam2_max: float):
    """:func:`damped_inverse` of a 3 x 3 matrix given as nested rows (e.g. ``B.tolist()``).

    Returns:
        the inverse as 9 floats (row-major) and the estimate s.
    """
    (a, b, c), (d, e, f), (g, h, i) = B
    a, e, i = a + _TINY, e + _TINY, i + _TINY
    inv, norm2 = _inv3(a, b, c, d, e, f, g, h, i)
    s = 1.0 / math.sqrt(norm2) if 0.0 < norm2 < math.inf else 0.0
    if s < eps2:
        lam2 = lam2_max * (1.0 - s / eps2)
        a, e, i = a + lam2 + _TINY, e + lam2 + _TINY, i + lam2 + _TINY
        inv, _ = _inv3(a, b, c, d, e, f, g, h, i)
    return inv, s
