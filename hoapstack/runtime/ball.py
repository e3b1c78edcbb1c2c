"""How fast the fist sent the ball: the one rule the task and the robot node measure by.

With s(t) = |v_b,xy(t)|^2 the ball's squared horizontal speed [m^2/s^2], S(t) is its
running maximum over the ticks that count: a tick with fist-ball contact and the tick
after it. Only horizontally, and only then, because a ball rolling off its stand's edge
gains speed, vertical and horizontal, that no punch gave it. The momentum is
m_b sqrt(S) [kg m/s].
"""

from __future__ import annotations

import math

from hoapstack.hal.types import GroundTruth


class BallSpeed:
    """The running maximum S of the ball's squared horizontal speed the fist gave.

    Attributes:
        s_max: S so far [m^2/s^2].
        touching: whether the fist touched the ball in the last tick seen.
    """

    __slots__ = ("s_max", "touching")

    def __init__(self) -> None:
        self.s_max = 0.0
        self.touching = False

    def see(self, truth: GroundTruth) -> float:
        """One tick's ground truth; how much S grew in it (0.0 when it did not)."""
        touching = "ball" in truth.contacts
        counts = touching or self.touching
        self.touching = touching
        if not counts:  # only speed the fist gives: rolling off the stand's edge adds some too
            return 0.0
        s = float(truth.ball_velocity[0] ** 2 + truth.ball_velocity[1] ** 2)
        if s <= self.s_max:
            return 0.0
        gain, self.s_max = s - self.s_max, s
        return gain

    @property
    def speed(self) -> float:
        """sqrt(S) [m/s]."""
        return math.sqrt(self.s_max)

    def momentum(self, mass: float) -> float:
        """m_b sqrt(S) [kg m/s] for a ball of ``mass`` [kg]."""
        return mass * math.sqrt(self.s_max)
