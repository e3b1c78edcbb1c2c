r"""ZMP compensation (Nagasaka): drive the measured ZMP to an objective ZMP by shifting the CoM.

Derivation (cart-table / mass-concentrated model, per unit mass). The moment
of the gravity-plus-inertia force f = (-m x'', -m(g + z'')) of the CoM about
a ground point p vanishes in y exactly when p is the ZMP:

.. math::

    p = x - \frac{z - z_p}{g + z''}\,x''
    \quad\Longleftrightarrow\quad
    x'' = \omega^2 (x - p), \qquad \omega^2 = \frac{g + z''}{z - z_p}

So with the CoM at x accelerating at x'', the measured ZMP is p. To see the
objective ZMP p_o instead the CoM must accelerate at x''* = w^2 (x - p_o),
that is x''* = x'' + w^2 (p - p_o): the current acceleration plus a correction
proportional to the ZMP error (x itself cancels, so no CoM estimate is
needed). Writing the CoM displacement commanded in tick i of length dt as
Delta r_i, the commanded acceleration is (Delta r_i - Delta r_{i-1}) / dt^2,
and the law per tick is

.. math::

    \Delta r_{i+1} = \Delta r_i + (\Delta r_i - \Delta r_{i-1})
                     + k\,K\,(p_i - p_o), \qquad K = \omega^2 dt^2
                     = \frac{(g + z'')\,dt^2}{z - z_p}

in x and in y. With k = 1 and an ideal servo this is dead-beat (the next
ZMP is p_o); 0 < k < 1 makes the commanded acceleration a first-order lag
of time constant dt / k towards w^2 (x - p_o). Under this law the robot
behaves as an inverted pendulum standing on p_o, which the inverted-pendulum
PID (:mod:`.ip_pid`) then moves to balance it.

A position-servoed robot is not a rigid cart: its servos' compliance gives a
lightly damped whole-body rocking mode (4-7 Hz in the DART model) in which
the ZMP swings by centimetres while the CoM moves by a fraction of a
millimetre (angular momentum, p = x - (z/g) x'' - L'/(m g)). Fed back at full
gain, the ZMP error excites that mode. The law therefore blends the ZMP
feedback with the same correction predicted from the model, where the
predicted ZMP is p^ = x - a_i / w^2 with the measured CoM x:

.. math::

    a_{i+1} = a_i + k\,[\beta\,\omega^2 (p_i - p_o)
              + (1 - \beta)\,\omega^2 (\hat p_i - p_o)],
    \qquad \omega^2(\hat p_i - p_o) = \omega^2 (x_i - p_o) - a_i

beta = 1 is the pure measured-ZMP law above; the default beta = 0.25 keeps a
quarter of the measured feedback, which removes model errors (a biased CoM
shifts the measured ZMP, not the predicted one) without exciting the mode.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hoapstack.constants import TICK


class ZmpCompensator:
    """Per-tick CoM displacement from the ZMP error.

    Args:
        dt: tick [s].
        gain: k in (0, 1]: fraction of the dead-beat acceleration correction per tick.
        beta: share of measured-ZMP feedback in [0, 1] (1: the pure law).
        max_speed: cap on |Delta r| / dt [m/s]; reaching it is counted in ``saturations``.
    """

    def __init__(self, dt: float = TICK, gain: float = 0.05, beta: float = 0.25,
                 max_speed: float = 0.3):
        if not 0.0 < gain <= 1.0:
            raise ValueError(f"gain must be in (0, 1], got {gain}")
        if not 0.0 <= beta <= 1.0:
            raise ValueError(f"beta must be in [0, 1], got {beta}")
        self.dt, self.gain, self.beta, self.max_speed = dt, gain, beta, max_speed
        self.delta = np.zeros(2)        # Delta r_i [m]
        self.delta_prev = np.zeros(2)   # Delta r_{i-1} [m]
        self.saturations = 0

    def reset(self, velocity: np.ndarray | None = None) -> None:
        """Start from a commanded CoM velocity [m/s] (zero: at rest, zero acceleration)."""
        v = np.zeros(2) if velocity is None else np.asarray(velocity, dtype=float)[:2]
        self.delta = v * self.dt
        self.delta_prev = self.delta.copy()

    def step(self, zmp: np.ndarray, zmp_objective: np.ndarray, omega2: float,
             com: np.ndarray | None = None) -> np.ndarray:
        """Advance one tick; returns Delta r_{i+1} [m], (2,).

        With a_i dt^2 = Delta r_i - Delta r_{i-1} and K = w^2 dt^2 (module docstring):

        .. math::

            \\Delta r_{i+1} = \\Delta r_i + a_i dt^2 + k \\beta K (p_i - p_o)
                + (1 - \\beta)\\,[k K (x_i - p_o) - k\\,a_i dt^2]

        and then capped at ``max_speed * dt`` in length.

        Args:
            zmp: measured ZMP p_i [m], (2,).
            zmp_objective: objective ZMP p_o [m], (2,).
            omega2: w^2 = (g + z'') / (z - z_p) [1/s^2].
            com: measured CoM x_i [m], (2,) or (3,), for the model share; None uses the
                pure law (beta = 1).
        """
        K = self.gain * omega2 * self.dt * self.dt  # k K of the docstring
        cap = self.max_speed * self.dt
        if com is None:  # the pure law: beta = 1, no model share
            saturated = compensation_update(self.delta, self.delta_prev, zmp, zmp_objective,
                                            zmp_objective, K, self.gain, 1.0, cap)
        else:
            saturated = compensation_update(self.delta, self.delta_prev, zmp, zmp_objective,
                                            com[:2], K, self.gain, self.beta, cap)
        self.saturations += saturated
        return self.delta.copy()

    @property
    def acceleration(self) -> np.ndarray:
        """Commanded CoM acceleration (Delta r_{i+1} - Delta r_i) / dt^2 [m/s^2], (2,)."""
        return (self.delta - self.delta_prev) / (self.dt * self.dt)

    @property
    def velocity(self) -> np.ndarray:
        """Commanded CoM velocity Delta r_{i+1} / dt [m/s], (2,)."""
        return self.delta / self.dt


@njit(cache=True)
def compensation_step(delta: np.ndarray, delta_prev: np.ndarray, zmp: np.ndarray,
                      zmp_objective: np.ndarray, com: np.ndarray, K: float, k: float,
                      beta: float, cap: float) -> tuple[np.ndarray, bool]:
    """Delta r_{i+1} of :meth:`ZmpCompensator.step` (K here is k K), capped at ``cap`` [m];
    and whether the cap applied.

    Compiled (numba): a handful of 2-vector operations in one call instead of one
    interpreter dispatch each; ``tests/wholebody`` checks it against numpy.
    """
    acc = delta - delta_prev                         # a_i dt^2, (2,)
    out = delta + acc + beta * K * (zmp - zmp_objective)
    if beta < 1.0:
        out += (1.0 - beta) * (K * (com - zmp_objective) - k * acc)
    length = math.hypot(out[0], out[1])
    if length > cap:
        return out * cap / length, True
    return out, False


@njit(cache=True)
def com_velocity_command(R_wb: np.ndarray, delta: np.ndarray, dt: float, k_height: float,
                         height: float, com_t: np.ndarray, sole_t: np.ndarray) -> np.ndarray:
    """v_C = R_wb^T [Delta r / dt; K_z (z_0 - z)], torso axes, z = e_z . R_wb (c_t - p_l,t):
    the commanded posture's CoM height over the left sole, world axes (compiled: one call)."""
    z_cmd = R_wb[2] @ (com_t - sole_t)
    v_world = np.array([delta[0] / dt, delta[1] / dt, k_height * (height - z_cmd)])
    return R_wb.T @ v_world


@njit(cache=True)
def compensation_update(delta: np.ndarray, delta_prev: np.ndarray, zmp: np.ndarray,
                        zmp_objective: np.ndarray, com: np.ndarray, K: float, k: float,
                        beta: float, cap: float) -> bool:
    """:meth:`ZmpCompensator.step` on its state (Delta r_i, Delta r_{i-1}), in place:
    Delta r_{i-1} <- Delta r_i <- Delta r_{i+1} (:func:`compensation_step`); returns
    whether the cap applied."""
    out, saturated = compensation_step(delta, delta_prev, zmp, zmp_objective, com, K, k, beta,
                                       cap)
    delta_prev[:] = delta
    delta[:] = out
    return saturated


def warm_up() -> None:
    """Compile (or load from numba's cache) the compensation's kernels before the loop."""
    z = np.zeros(2)
    compensation_step(z, z, z, z, z, 1.0, 0.05, 0.25, 3e-4)
    compensation_update(z.copy(), z.copy(), z, z, z, 1.0, 0.05, 0.25, 3e-4)
    x = np.zeros(18)  # the IK's target positions: views of one stacked buffer
    com_velocity_command(np.eye(3), z, 1e-3, 1.0, 0.2, x[0:3], x[6:18].reshape(2, 6)[0, :3])
