"""Objective ZMP from an inverted-pendulum PID on the CoM velocity.

Derivation. Under ZMP compensation the CoM is an inverted pendulum on the
objective ZMP p_o: x'' = w^2 (x - p_o). Differentiating with w constant,
v'' = w^2 (v - p_o') for the CoM velocity v = x'. Choose

.. math::

    p_o' = K_P (v - v_{ref}) + K_I \\int (v - v_{ref})\\,dt + K_D (v' - v'_{ref})

With e = v - v_ref, E = int e dt and v_ref constant, v'' = e'' gives

.. math::

    E''' + \\omega^2 K_D E'' + \\omega^2 (K_P - 1) E' + \\omega^2 K_I E = \\omega^2 v_{ref}

Routh-Hurwitz: stable iff K_D > 0, K_P > 1, K_I > 0 and
w^2 K_D (K_P - 1) > K_I; then e = E' -> 0 (the final value of a stable loop
with constant input), i.e. v -> v_ref. The signs say: to speed up forwards
the ZMP must move backwards behind the CoM. Placing the three poles at -lam:
K_D = 3 lam / w^2, K_P = 1 + 3 lam^2 / w^2, K_I = lam^3 / w^2.

The CoM acceleration v' fed to the D term is the one ZMP compensation
commands (what the robot does when the inner loop works; the measured
w^2 (x - p) carries the servo-compliance rocking mode).
Position mode: v_ref = v_ff + K_C (x_ref - x).
The objective ZMP is kept inside a (shrunk) support polygon; while it is held
at the edge the integral does not wind up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from hoapstack.constants import TICK
from hoapstack.wholebody.zmp import SupportPolygon, polygon_margin, project_point


@dataclass(frozen=True, slots=True)
class PidGains:
    """Gains of the inverted-pendulum PID (per axis, same for x and y)."""

    kp: float
    ki: float
    kd: float

    @classmethod
    def from_poles(cls, lam: float, omega2: float) -> PidGains:
        """Triple closed-loop pole at -lam [1/s] for a pendulum of w^2 = omega2 [1/s^2]."""
        return cls(kp=1.0 + 3.0 * lam * lam / omega2, ki=lam ** 3 / omega2, kd=3.0 * lam / omega2)

    def is_stable(self, omega2: float) -> bool:
        """Routh-Hurwitz condition of the closed loop above."""
        return (self.kd > 0 and self.kp > 1 and self.ki > 0
                and omega2 * self.kd * (self.kp - 1.0) > self.ki)


class InvertedPendulumPid:
    """Integrates p_o' into the objective ZMP, both axes at once.

    Args:
        gains: PID gains.
        dt: tick [s].


    Attributes:
        terms: the last step's three terms of p_o' [m/s], (6,): K_P e (x, y), K_I E_{i+1}
            (x, y), K_D (v' - v'_ref) (x, y); written in place each step (for logs and
            recordings: their sum times dt is the step of p_o before the polygon).
    """

    def __init__(self, gains: PidGains, dt: float = TICK):
        self.gains, self.dt = gains, dt
        self.zmp_objective = np.zeros(2)
        self.integral = np.zeros(2)  # int (v - v_ref) dt [m]
        self.terms = np.zeros(6)

    def reset(self, zmp_objective: np.ndarray) -> None:
        """Start with p_o at a point [m] (the measured ZMP) and no integral."""
        self.zmp_objective[:] = zmp_objective[:2]
        self.integral[:] = 0.0
        self.terms[:] = 0.0

    def step(self, v: np.ndarray, a: np.ndarray, v_ref: np.ndarray, a_ref: np.ndarray,
             polygon: SupportPolygon | None = None) -> np.ndarray:
        """One tick of p_o' (module docstring), integrated: returns the objective ZMP [m], (2,).

        .. math::

            E_{i+1} = E_i + e\\,dt,\\quad
            p_{o,i+1} = p_{o,i} + dt\\,[K_P e + K_I E_{i+1} + K_D (v' - v'_{ref})],
            \\quad e = v - v_{ref}

        Args:
            v, a: CoM velocity [m/s] and acceleration [m/s^2], (2,) each (x, y).
            v_ref, a_ref: reference CoM velocity and its derivative, (2,) each.
            polygon: a support polygon to keep p_o in; while p_o is held at its edge
                the integral E stays (anti-windup).
        """
        g = self.gains
        if polygon is None:
            return pid_update(self.zmp_objective, self.integral, self.terms, v, a, v_ref, a_ref,
                              g.kp, g.ki, g.kd, self.dt, _NO_EDGES, _NO_OFFSETS)
        return pid_update(self.zmp_objective, self.integral, self.terms, v, a, v_ref, a_ref,
                          g.kp, g.ki, g.kd, self.dt, polygon.normals, polygon.offsets)


_NO_EDGES, _NO_OFFSETS = np.zeros((0, 2)), np.zeros(0)  # no polygon: no edge to hold p_o in


@njit(cache=True)
def pid_update(p_o: np.ndarray, E: np.ndarray, terms: np.ndarray, v: np.ndarray,
               a: np.ndarray, v_ref: np.ndarray, a_ref: np.ndarray, kp: float, ki: float,
               kd: float, dt: float, normals: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """:meth:`InvertedPendulumPid.step` on its state arrays p_o, E (2,) and ``terms`` (6,),
    in place; returns a copy of the new p_o.

    p_{o,i+1} and E_{i+1} from :func:`pid_step`; when p_{o,i+1} is outside the polygon
    n_k . x <= b_k (``normals``, ``offsets``; none given: no polygon) it is projected onto
    it and E stays (anti-windup).
    """
    E_next, p_next = pid_step(p_o, E, v, a, v_ref, a_ref, kp, ki, kd, dt, terms)
    if len(offsets) and polygon_margin(normals, offsets, p_next) < 0.0:
        p_next = project_point(normals, offsets, p_next)
    else:
        E[:] = E_next
    p_o[:] = p_next
    return p_next


@njit(cache=True)
def pid_step(p_o: np.ndarray, E: np.ndarray, v: np.ndarray, a: np.ndarray, v_ref: np.ndarray,
             a_ref: np.ndarray, kp: float, ki: float, kd: float, dt: float,
             terms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """E_{i+1} and p_{o,i+1} of :meth:`InvertedPendulumPid.step` (before the polygon); the
    three terms K_P e, K_I E_{i+1}, K_D (v' - v'_ref) into ``terms`` (6,) (x, y each).

    Compiled (numba): a handful of 2-vector operations in one call instead of one
    interpreter dispatch each; ``tests/wholebody`` checks it against numpy. Per axis the
    sum is (P + I) + D, the order of the formula, so the result does not depend on the
    terms being kept.
    """
    E_next = np.empty(2)
    p_next = np.empty(2)
    for i in range(2):
        e = v[i] - v_ref[i]
        E_next[i] = E[i] + e * dt
        P, I, D = kp * e, ki * E_next[i], kd * (a[i] - a_ref[i])  # noqa: E741
        terms[i], terms[2 + i], terms[4 + i] = P, I, D
        p_next[i] = p_o[i] + dt * (P + I + D)
    return E_next, p_next


def warm_up() -> None:
    """Compile (or load from numba's cache) :func:`pid_step` before a controller's loop."""
    z = np.zeros(2)
    pid_step(z, z, z, z, z, z, 1.0, 1.0, 1.0, 1e-3, np.zeros(6))
    for normals, offsets in ((_NO_EDGES, _NO_OFFSETS), (np.ones((4, 2)), np.ones(4))):
        pid_update(z.copy(), z.copy(), np.zeros(6), z, z, z, z, 1.0, 1.0, 1.0, 1e-3, normals,
                   offsets)
