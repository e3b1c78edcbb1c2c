"""The right-fist target trajectory of the ball punch, in the torso (base) frame.

Three phases:

1. raise [t_raise, t_raise + T_raise]: a minimum-jerk straight line from the
   fist's starting position to the pre-punch point (arm raised forward,
   elbow bent), s(u) = 10 u^3 - 15 u^4 + 6 u^5, u = (t - t_raise) / T_raise;
2. hold until t_a;
3. punch: x(t) = p sin(2 pi f (t - t_a)) + q, y and z held, for the
   out-stroke (a quarter period, to the peak q + p, after the impact); then
   back to q by minimum jerk over ``return_duration``. (The paper's form; its
   p = 0.03, q = 0.21 do not fit this model's reach, whose fully stretched
   fist is at x = 0.213 m. Following the sinusoid further would stop the fist
   at 0.57 m/s at q or drive the elbow into its flexion limit at q - p.)

The fitted numbers: pre-punch point (0.13, -0.10, 0.06) m (0.16 m from the
shoulder; upper arm down-forward, elbow bent), f = 1.5 Hz as in the paper and
p = 0.045 m, the largest stroke whose start (fist at p 2 pi f = 0.42 m/s)
stays within the joints' 5 rad/s limit; the peak x = q + p = 0.175 m is well
inside the reach. t_a = 2.1 s, and the ball is placed where the fist is at
x = q + 0.75 p (phase 49 deg, 0.09 s after t_a, fist at 0.28 m/s), so the
impact is near 2.2 s like the paper's snapshots.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit


@dataclass(frozen=True, slots=True)
class PunchParams:
    """Parameters of the fist trajectory (torso frame, [m], [s], [Hz])."""

    pre_punch: tuple[float, float, float] = (0.13, -0.10, 0.06)
    t_raise: float = 0.3
    raise_duration: float = 1.2
    t_a: float = 2.1
    p: float = 0.045
    frequency: float = 1.5
    return_duration: float = 0.5

    @property
    def q(self) -> float:
        """The sinusoid's offset: the pre-punch x [m]."""
        return self.pre_punch[0]

    def contact_x(self, fraction: float = 0.75) -> float:
        """Fist x [m] at which a ball should be met: q + fraction * p."""
        return self.q + fraction * self.p


class PunchTrajectory:
    """Fist target position and velocity at time t.

    Args:
        start: fist position at the start of the run [m], (3,), torso frame.
        params: the trajectory parameters.
    """

    def __init__(self, start: np.ndarray, params: PunchParams = PunchParams()):
        self.start = np.array(start, dtype=float)
        self.params = params
        self.pre = np.array(params.pre_punch, dtype=float)

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Target fist position [m] and velocity [m/s] at time t [s], (3,) each."""
        P = self.params
        return fist_target(t, self.start, self.pre, P.t_raise, P.raise_duration, P.t_a, P.p,
                           P.frequency, P.return_duration)


@njit(cache=True)
def minimum_jerk(u: float) -> tuple[float, float]:
    """s(u) = 10 u^3 - 15 u^4 + 6 u^5 and ds/du = 30 u^2 (1 - u)^2, u in [0, 1]."""
    return u ** 3 * (10.0 - 15.0 * u + 6.0 * u * u), 30.0 * u * u * (1.0 - u) ** 2


@njit(cache=True)
def fist_target(t: float, start: np.ndarray, pre: np.ndarray, t_raise: float,
                raise_duration: float, t_a: float, p: float, frequency: float,
                return_duration: float) -> tuple[np.ndarray, np.ndarray]:
    """The three phases of the module docstring at time t [s]: target fist position [m] and
    velocity [m/s], (3,) each, from the fist's start and the pre-punch point (3,) each
    (:class:`PunchParams`' fields; q = pre[0])."""
    u = (t - t_raise) / raise_duration
    if u <= 0.0:
        return start.copy(), np.zeros(3)
    if u < 1.0:  # raise: x = start + s(u) (pre - start)
        s, ds = minimum_jerk(u)
        span = pre - start
        return start + s * span, (ds / raise_duration) * span
    q = pre[0]
    x, vx = q, 0.0
    tau = t - t_a
    quarter = 0.25 / frequency
    if 0.0 < tau <= quarter:  # out-stroke: x = p sin(2 pi f tau) + q
        w = 2.0 * math.pi * frequency
        x = p * math.sin(w * tau) + q
        vx = p * w * math.cos(w * tau)
    elif quarter < tau < quarter + return_duration:  # min-jerk back to q
        s, ds = minimum_jerk((tau - quarter) / return_duration)
        x = q + p * (1.0 - s)
        vx = -p * ds / return_duration
    target = np.array([x, pre[1], pre[2]])
    return target, np.array([vx, 0.0, 0.0])


def warm_up() -> None:
    """Compile (or load from numba's cache) :func:`fist_target` before a controller's loop."""
    z = np.zeros(3)
    fist_target(0.0, z, z, 0.3, 1.2, 2.1, 0.045, 1.5, 0.5)
