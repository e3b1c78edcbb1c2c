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
from numba import njit


@njit(cache=True)
def quiet_sample(zmp: np.ndarray, com: np.ndarray, com_velocity: np.ndarray,
                 max_speed: float, sums: np.ndarray) -> bool:
    """Add d = p_meas - c_model (x-y) and d^2 to ``sums`` (2, 2) (rows: sum of d, of d^2)
    when the CoM is quiet, |c'| (x-y) < max_speed; returns whether it was."""
    if math.hypot(com_velocity[0], com_velocity[1]) >= max_speed:
        return False
    for i in range(2):
        d = zmp[i] - com[i]
        sums[0, i] += d
        sums[1, i] += d * d
    return True


@dataclass
class ComBiasEstimate:
    """The running estimate of b (module docstring) [m].

    Attributes:
        max_speed: quiet stance: |c'| (x-y) below this [m/s].
        min_samples: ticks before an estimate is given.
        samples: quiet ticks seen.
        sums: the sums of p_meas - c_model (row 0) and of its square (row 1), (2, 2).
    """

    max_speed: float = 0.002
    min_samples: int = 100
    samples: int = 0
    sums: np.ndarray = field(default_factory=lambda: np.zeros((2, 2)))

    def see(self, zmp: np.ndarray, com: np.ndarray, com_velocity: np.ndarray) -> None:
        """One tick: measured ZMP [m], modelled CoM [m] and its velocity [m/s] (x-y used)."""
        self.samples += quiet_sample(zmp, com, com_velocity, self.max_speed, self.sums)

    @property
    def bias(self) -> np.ndarray | None:
        """b [m], (2,), or None before ``min_samples`` quiet ticks."""
        if self.samples < self.min_samples:
            return None
        return self.sums[0] / self.samples

    @property
    def spread(self) -> np.ndarray | None:
        """Standard deviation of p_meas - c_model over the quiet ticks [m], (2,)."""
        b = self.bias
        if b is None:
            return None
        return np.sqrt(np.maximum(self.sums[1] / self.samples - b * b, 0.0))

    def summary(self) -> dict:
        """JSON-able: ``com_bias_mm`` (x, y) or None, its spread, the quiet ticks."""
        b, s = self.bias, self.spread
        return {"com_bias_mm": None if b is None else [round(float(v) * 1e3, 3) for v in b],
                "com_bias_spread_mm": None if s is None else [round(float(v) * 1e3, 3)
                                                              for v in s],
                "com_bias_samples": self.samples}


def warm_up() -> None:
    """Compile (or load from numba's cache) :func:`quiet_sample` before a controller's loop."""
    z = np.zeros(3)
    quiet_sample(z[:2], z, z, 0.002, np.zeros((2, 2)))
