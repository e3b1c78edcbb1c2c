"""CoM references for the controller: position mode (gain K_C) and velocity mode (the policy's).

Position mode: the reference CoM position x_r(t) [m] with its derivatives,
and the IP PID is fed v_ref = x_r' + K_C (x_r - x). Velocity mode: an
external desired CoM velocity v_ref (the learned policy's action a along
the psi line: v = a (sin psi, cos psi), psi = pi/3, a new value every 50 ms).

Schedules (:class:`Hold`, :class:`Step`, :class:`Sine`) give a reference at
time t relative to the CoM where the run started (``origin``); ``parse``
reads them from the CLI's ``--com-ref`` text.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hoapstack.exceptions import HoapError

PSI = math.pi / 3.0  # the movement line: the support polygon's long diagonal direction
PSI_DIR = np.array([math.sin(PSI), math.cos(PSI)])  # (x, y) unit vector of the psi line


class ComReferenceError(HoapError):
    """A CoM reference that cannot be parsed or used."""


@dataclass(frozen=True, slots=True)
class ComReference:
    """What the controller tracks this tick (world x-y).

    Attributes:
        mode: "position" or "velocity".
        position: x_r [m], (2,) (position mode).
        velocity: x_r' (position mode feed-forward) or the commanded v_ref [m/s], (2,).
        acceleration: x_r'' [m/s^2], (2,).
    """

    mode: str
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray

    @classmethod
    def hold(cls, position: np.ndarray) -> ComReference:
        """Hold a CoM position [m]."""
        z = np.zeros(2)
        return cls("position", np.asarray(position, dtype=float)[:2], z, z)

    @classmethod
    def along_psi(cls, a: float) -> ComReference:
        """Velocity mode: CoM velocity a [m/s] along psi: x' = sin(psi) a, y' = cos(psi) a."""
        z = np.zeros(2)
        return cls("velocity", z, a * PSI_DIR, z)


@dataclass(frozen=True, slots=True)
class Hold:
    """Hold the starting CoM."""

    def at(self, t: float, origin: np.ndarray) -> ComReference:
        return ComReference.hold(origin)


@dataclass(frozen=True, slots=True)
class Step:
    """A step of ``size`` [m] along the psi line at time ``t0`` [s]."""

    size: float
    t0: float = 0.5

    def at(self, t: float, origin: np.ndarray) -> ComReference:
        s = self.size if t >= self.t0 else 0.0
        return ComReference.hold(np.asarray(origin[:2]) + s * PSI_DIR)


@dataclass(frozen=True, slots=True)
class Sine:
    """x_r = origin + A sin(2 pi f (t - t0)) along the psi line after t0 [s] (A [m], f [Hz])."""

    amplitude: float
    frequency: float
    t0: float = 0.5

    def at(self, t: float, origin: np.ndarray) -> ComReference:
        if t < self.t0:
            return ComReference.hold(origin)
        w = 2.0 * math.pi * self.frequency
        ph = w * (t - self.t0)
        A = self.amplitude
        return ComReference("position", np.asarray(origin[:2]) + A * math.sin(ph) * PSI_DIR,
                            A * w * math.cos(ph) * PSI_DIR, -A * w * w * math.sin(ph) * PSI_DIR)


Schedule = Hold | Step | Sine


def parse(text: str) -> Schedule:
    """``hold`` | ``step:SIZE_M[:T0_S]`` | ``sine:AMPLITUDE_M:FREQ_HZ[:T0_S]`` -> a schedule."""
    parts = text.strip().lower().split(":")
    kind, args = parts[0], parts[1:]
    try:
        values = [float(a) for a in args]
    except ValueError:
        raise ComReferenceError(f"--com-ref {text!r}: numbers expected after {kind!r}") from None
    if any(not math.isfinite(v) for v in values):
        raise ComReferenceError(f"--com-ref {text!r}: values must be finite")
    if kind == "hold" and not values:
        return Hold()
    if kind == "step" and len(values) in (1, 2):
        if abs(values[0]) > 0.05:
            raise ComReferenceError(f"--com-ref {text!r}: step must be within +-0.05 m")
        return Step(*values)
    if kind == "sine" and len(values) in (2, 3):
        if abs(values[0]) > 0.03 or not 0 < values[1] <= 5:
            raise ComReferenceError(f"--com-ref {text!r}: amplitude within 0.03 m, 0 < f <= 5 Hz")
        return Sine(*values)
    raise ComReferenceError(f"--com-ref {text!r}: expected hold, step:SIZE[:T0] or "
                            "sine:AMP:FREQ[:T0]")
