"""Watching the CoM model error: the measured ZMP against the modelled CoM in quiet stance.

The controller's CoM comes from its model (q and the link masses); a robot whose masses
or CoMs differ (a real one) has its true CoM elsewhere, and the controller never sees it:
its ZMP law takes most of the ZMP from the same model. The sole sensors do see it. For
the linear inverted pendulum the ZMP is

.. math::

    p = c - \\frac{z}{g} \\ddot c

so while the CoM is quiet (|c'| below ``max_speed``, hence c'' small too) the measured
ZMP is the true CoM's ground projection, and the CoM model error in x-y is

.. math::

    b = \\overline{p_{meas} - c_{model}}

averaged over the quiet ticks, with its standard deviation. The estimate is watched, not
acted on: by measurement (``docs/robustness.md``) the stack stands under every
plant-error preset without correcting it, and a correction would also cancel the paper's
model-error experiment. A robot node reports it, and a large one is worth a look before
a run (sole sensors off, a payload, a wrong calibration).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class ComBiasEstimate:
    """The running estimate of b (module docstring) [m].

    Attributes:
        max_speed: quiet stance: |c'| (x-y) below this [m/s].
        min_samples: ticks before an estimate is given.
        samples: quiet ticks seen.
    """

    max_speed: float = 0.002
    min_samples: int = 100
    samples: int = 0
    _sum: np.ndarray = field(default_factory=lambda: np.zeros(2))
    _sum_sq: np.ndarray = field(default_factory=lambda: np.zeros(2))

    def see(self, zmp: np.ndarray, com: np.ndarray, com_velocity: np.ndarray) -> None:
        """One tick: measured ZMP [m], modelled CoM [m] and its velocity [m/s] (x-y used).

        On plain floats (the same float64 operations as on the arrays, without a numpy
        dispatch per operation: a tick's budget is tens of microseconds)."""
        vx, vy = com_velocity[:2].tolist()
        if math.hypot(vx, vy) >= self.max_speed:
            return
        zx, zy = zmp[:2].tolist()
        cx, cy = com[:2].tolist()
        dx, dy = zx - cx, zy - cy  # p_meas - c_model
        s, sq = self._sum, self._sum_sq
        s[0] += dx
        s[1] += dy
        sq[0] += dx * dx
        sq[1] += dy * dy
        self.samples += 1

    @property
    def bias(self) -> np.ndarray | None:
        """b [m], (2,), or None before ``min_samples`` quiet ticks."""
        if self.samples < self.min_samples:
            return None
        return self._sum / self.samples

    @property
    def spread(self) -> np.ndarray | None:
        """Standard deviation of p_meas - c_model over the quiet ticks [m], (2,)."""
        b = self.bias
        if b is None:
            return None
        return np.sqrt(np.maximum(self._sum_sq / self.samples - b * b, 0.0))

    def summary(self) -> dict:
        """JSON-able: ``com_bias_mm`` (x, y) or None, its spread, the quiet ticks."""
        b, s = self.bias, self.spread
        return {"com_bias_mm": None if b is None else [round(float(v) * 1e3, 3) for v in b],
                "com_bias_spread_mm": None if s is None else [round(float(v) * 1e3, 3)
                                                              for v in s],
                "com_bias_samples": self.samples}
