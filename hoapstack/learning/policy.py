"""The Gaussian RBF policy shared by both learners (Matsubara et al. 2008, eq. 24).

.. math::

    \\pi(a \\mid x; \\theta) = \\frac{1}{\\sqrt{2\\pi}\\,\\sigma}
        \\exp\\Big(-\\frac{(a - \\mu(x))^2}{2\\sigma^2}\\Big),
    \\qquad \\mu(x) = \\theta^T \\phi(x)

The action a is the desired CoM speed along the movement line [m/s]. sigma is
either fixed or learned through s = log sigma (then it is the last entry of the
parameter vector). Gradients of log pi:

.. math::

    \\partial_\\theta \\log\\pi = \\frac{a - \\mu}{\\sigma^2}\\,\\phi(x), \\qquad
    \\partial_s \\log\\pi = \\frac{(a - \\mu)^2}{\\sigma^2} - 1

One interface for both learners: the actor-critic moves ``params`` along
grad log pi; CMA-ES searches ``params`` directly and scores the deterministic
mode (the mean). ``params`` is a flat vector so that both see the same thing.
"""

from __future__ import annotations

import math

import numpy as np

from hoapstack.exceptions import HoapError
from hoapstack.learning.features import RbfFeatures

_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


class PolicyError(HoapError):
    """Bad policy parameters."""


class GaussianPolicy:
    """pi(a | x) = N(theta^T phi(x), sigma^2).

    Args:
        features: the feature map phi.
        sigma: exploration noise [m/s] (the initial value when learned).
        learn_sigma: include s = log sigma in ``params``.
        theta: initial weights (n,); zeros = the initial policy, CoM held still.
        sigma_bounds: clip of a learned sigma [m/s], so exploration neither dies nor explodes.
    """

    def __init__(self, features: RbfFeatures, sigma: float = 0.02, *, learn_sigma: bool = False,
                 theta=None, sigma_bounds: tuple[float, float] = (1e-3, 0.2)):
        if not (math.isfinite(sigma) and sigma > 0):
            raise PolicyError(f"sigma must be a finite number > 0, got {sigma}")
        self.features = features
        self.learn_sigma = learn_sigma
        self.sigma_bounds = sigma_bounds
        self.theta = np.zeros(features.size) if theta is None else self._check(theta)
        self._log_sigma = math.log(sigma)

    def _check(self, theta) -> np.ndarray:
        theta = np.array(theta, dtype=float)
        if theta.shape != (self.features.size,) or not np.all(np.isfinite(theta)):
            raise PolicyError(f"theta must be finite with shape ({self.features.size},), "
                              f"got shape {theta.shape}")
        return theta

    # -- parameters -----------------------------------------------------------------------
    @property
    def sigma(self) -> float:
        """Exploration noise [m/s]."""
        lo, hi = self.sigma_bounds
        return min(max(math.exp(self._log_sigma), lo), hi)

    @property
    def n_params(self) -> int:
        return self.features.size + (1 if self.learn_sigma else 0)

    @property
    def params(self) -> np.ndarray:
        """Flat parameter vector: theta, then log sigma if learned (a copy)."""
        if self.learn_sigma:
            return np.append(self.theta, self._log_sigma)
        return self.theta.copy()

    @params.setter
    def params(self, value) -> None:
        value = np.asarray(value, dtype=float)
        if value.shape != (self.n_params,):
            raise PolicyError(f"params must have shape ({self.n_params},), got {value.shape}")
        self.theta = self._check(value[: self.features.size])
        if self.learn_sigma:
            lo, hi = self.sigma_bounds
            self._log_sigma = float(np.clip(value[-1], math.log(lo), math.log(hi)))

    # -- the distribution -----------------------------------------------------------------
    def mean(self, x) -> float | np.ndarray:
        """mu(x) = theta^T phi(x) [m/s]: the deterministic mode. x (2,) or (m, 2)."""
        mu = self.features(x) @ self.theta
        return float(mu) if np.ndim(mu) == 0 else mu

    def sample(self, x, rng: np.random.Generator) -> float:
        """a ~ N(mu(x), sigma^2) [m/s]."""
        return float(self.mean(x)) + self.sigma * float(rng.standard_normal())

    def log_prob(self, x, a: float) -> float:
        """log pi(a | x)."""
        z = (a - float(self.mean(x))) / self.sigma
        return -0.5 * z * z - math.log(self.sigma) - _LOG_SQRT_2PI

    def grad_log_prob(self, x, a: float) -> np.ndarray:
        """d log pi(a | x) / d params, same layout as ``params``."""
        phi = self.features(x)
        sigma = self.sigma
        err = a - float(phi @ self.theta)
        g = (err / sigma**2) * phi
        if self.learn_sigma:
            g = np.append(g, (err / sigma) ** 2 - 1.0)
        return g

    def copy(self) -> GaussianPolicy:
        """An independent policy with the same features and parameters."""
        out = GaussianPolicy(self.features, self.sigma, learn_sigma=self.learn_sigma,
                             theta=self.theta, sigma_bounds=self.sigma_bounds)
        out._log_sigma = self._log_sigma
        return out
