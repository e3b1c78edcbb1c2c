"""Normalised Gaussian radial basis features on an even grid (Matsubara et al. 2008, sec. 4.2).

The state is x = (CoM x position [m], time t [s]). 10 x 10 centres sit on an even
grid over the box [com_lo, com_hi] x [t_lo, t_hi]; the paper's box in t is
(0.5, 4.0) s. Its CoM range is garbled in the text, so the box in CoM x is a
parameter: by default the reach of the CoM along the movement line psi = pi/3
inside the crouched stance's support polygon (x in [-0.047, 0.047] m) less a
margin, i.e. [-0.04, 0.04] m.

Widths: one standard deviation per axis equal to the grid spacing along that
axis. With sigma = spacing, neighbouring bumps overlap at exp(-1/2) = 0.61 of
their peak, so the normalised features interpolate smoothly between centres
(a narrower width turns the normalised net into a step function, a wider one
blurs the 10 x 10 resolution away).

.. math::

    g_i(x) = \\exp\\Big(-\\tfrac12 \\sum_d \\big((x_d - c_{i,d}) / s_d\\big)^2\\Big),
    \\qquad \\phi_i(x) = g_i(x) / \\sum_j g_j(x)

so that sum_i phi_i(x) = 1 everywhere, also outside the box (there the nearest
centres dominate: the feature map saturates instead of vanishing).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hoapstack.exceptions import HoapError


class FeatureError(HoapError):
    """Bad feature parameters or a state of the wrong shape."""


@dataclass(frozen=True, slots=True)
class RbfFeatures:
    """10 x 10 (configurable) normalised Gaussian RBFs over (CoM x [m], t [s]).

    Attributes:
        com_range: (lo, hi) of the centre grid in CoM x [m].
        t_range: (lo, hi) of the centre grid in time [s].
        n_com, n_t: centres per axis.
        width_scale: width per axis as a multiple of the grid spacing.
    """

    com_range: tuple[float, float] = (-0.04, 0.04)
    t_range: tuple[float, float] = (0.5, 4.0)
    n_com: int = 10
    n_t: int = 10
    width_scale: float = 1.0
    centres: np.ndarray = field(init=False, repr=False)   # (n, 2), CoM-major
    widths: np.ndarray = field(init=False, repr=False)    # (2,) [m], [s]

    def __post_init__(self):
        for name, (lo, hi) in (("com_range", self.com_range), ("t_range", self.t_range)):
            if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
                raise FeatureError(f"{name} must be finite with hi > lo, got {(lo, hi)}")
        if self.n_com < 2 or self.n_t < 2:
            raise FeatureError(f"need at least 2 centres per axis, got {self.n_com} x {self.n_t}")
        if not self.width_scale > 0:
            raise FeatureError(f"width_scale must be > 0, got {self.width_scale}")
        cx = np.linspace(*self.com_range, self.n_com)
        ct = np.linspace(*self.t_range, self.n_t)
        grid = np.stack(np.meshgrid(cx, ct, indexing="ij"), axis=-1).reshape(-1, 2)
        widths = self.width_scale * np.array([cx[1] - cx[0], ct[1] - ct[0]])
        for name, value in (("centres", grid), ("widths", widths)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @property
    def size(self) -> int:
        """Number of features n = n_com * n_t."""
        return self.n_com * self.n_t

    @property
    def axes(self) -> tuple[np.ndarray, np.ndarray]:
        """The centre positions along CoM x [m] and t [s]."""
        return (np.linspace(*self.com_range, self.n_com), np.linspace(*self.t_range, self.n_t))

    def __call__(self, x) -> np.ndarray:
        """phi(x) for one state (2,) -> (n,), or a batch (m, 2) -> (m, n)."""
        x = np.asarray(x, dtype=float)
        if x.shape[-1:] != (2,) or x.ndim > 2:
            raise FeatureError(f"state must have shape (2,) or (m, 2), got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise FeatureError(f"state must be finite, got {x}")
        z = (x[..., None, :] - self.centres) / self.widths        # (..., n, 2)
        e = -0.5 * np.einsum("...d,...d->...", z, z)                # (..., n)
        e -= e.max(axis=-1, keepdims=True)  # normalisation makes the shift free; avoids 0/0
        g = np.exp(e)
        return g / g.sum(axis=-1, keepdims=True)

    def params(self) -> dict[str, np.ndarray]:
        """The parameters as arrays, for export (see :mod:`hoapstack.learning.export`)."""
        return {"rbf_com_range": np.array(self.com_range, dtype=float),
                "rbf_t_range": np.array(self.t_range, dtype=float),
                "rbf_shape": np.array([self.n_com, self.n_t], dtype=np.int64),
                "rbf_width_scale": np.array(self.width_scale, dtype=float)}

    @classmethod
    def from_params(cls, p: dict[str, np.ndarray]) -> RbfFeatures:
        """Inverse of :meth:`params`."""
        n_com, n_t = (int(v) for v in p["rbf_shape"])
        c0, c1 = (float(v) for v in p["rbf_com_range"])
        t0, t1 = (float(v) for v in p["rbf_t_range"])
        return cls((c0, c1), (t0, t1), n_com, n_t,
                   float(p["rbf_width_scale"]))
