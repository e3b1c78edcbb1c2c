"""CoM references that switch without a step: velocity commands in, holds out, and back.

The controller is fed v_ref = x_r' + K_C (x_r - x) in position mode and the commanded
velocity in velocity mode (:mod:`hoapstack.wholebody.references`). Switching from a
velocity v_0 straight to a hold at the CoM x_e steps v_ref from v_0 to 0; instead
the hold's reference decelerates over T [s] with the minimum-jerk profile s,

.. math::

    x_r(t) = x_e + v_0 T I(t/T),\\quad x_r' = v_0 (1 - s(t/T)),\\quad
    x_r'' = -v_0 s'(t/T) / T,\\qquad I(u) = \\int_0^u (1 - s),

so v_ref is continuous at the switch and the hold ends v_0 T / 2 past x_e (where a CoM
that stops smoothly comes to rest). Back to commands, the velocity fades in,
v_ref = s(t/T) v. Both are pure functions of time since the switch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hoapstack.runtime.ramp import min_jerk, min_jerk_decay_integral
from hoapstack.wholebody.references import PSI_DIR, ComReference


@dataclass(frozen=True, slots=True)
class HoldBlend:
    """Hold the CoM at ``x_e`` [m], (2,), after decelerating from ``v0`` [m/s], (2,), over
    ``duration`` [s] (module docstring)."""

    x_e: np.ndarray
    v0: np.ndarray
    duration: float

    def at(self, tau: float) -> ComReference:
        """The reference ``tau`` [s] after the switch."""
        T = self.duration
        if T <= 0.0 or tau >= T:
            return ComReference.hold(self.x_e + 0.5 * T * self.v0)
        u = tau / T
        s, ds, _ = min_jerk(u)
        return ComReference("position", self.x_e + self.v0 * (T * min_jerk_decay_integral(u)),
                            self.v0 * (1.0 - s), -self.v0 * (ds / T))

    @property
    def rest(self) -> np.ndarray:
        """Where the hold ends [m], (2,)."""
        return self.x_e + 0.5 * self.duration * self.v0


@dataclass(frozen=True, slots=True)
class FadeIn:
    """Velocity commands along psi fading in over ``duration`` [s]."""

    duration: float

    def at(self, tau: float, a: float) -> ComReference:
        """The reference ``tau`` [s] after the switch for the command ``a`` [m/s] along psi."""
        s = 1.0 if self.duration <= 0.0 else min_jerk(tau / self.duration)[0]
        return ComReference("velocity", np.zeros(2), (s * a) * PSI_DIR, np.zeros(2))


def feed_forward(ref: ComReference) -> np.ndarray:
    """The reference's velocity part [m/s], (2,): what the next blend starts from."""
    return np.array(ref.velocity, dtype=float)
