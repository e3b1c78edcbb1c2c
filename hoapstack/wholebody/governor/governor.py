"""The reference governor: whatever CoM velocity is commanded, the reference stays where
the robot can stop it.

A velocity command is a bound on speed, not on place: 0.2 m/s held for 0.7 s takes the
CoM reference out of a 94 mm long support polygon. The governor sits between the
commands and the controller. Each tick it takes the commanded CoM velocity v_c [m/s],
(2,) world (a command a along psi is v_c = a (sin psi, cos psi)), and returns the
velocity v nearest to it (Euclidean) that keeps the integrated reference
x_{i+1} = x_i + v dt where the robot can always stop it:

.. math::

    |v| \\le v_{max}, \\qquad |v - v_{prev}| \\le c, \\qquad
    n_k \\cdot v \\le s_k = \\sqrt{2 a_e h_k} - a_e\\,dt / 2 \\;\\; \\forall k,

with h_k = b_k - n_k . x_i the distance of the reference to edge k of the polygon
shrunk by ``margin`` (half-planes n_k . x <= b_k), and c the acceleration credit: a
bucket that fills at a_max per second up to a_max T (T the decision period) and that
every change of the governed velocity empties by |v - v_prev|.

- **Speed**: what the command validator already enforces (deploy/validate.py).
- **Acceleration**: over any window |v(t_2) - v(t_1)| <= a_max (t_2 - t_1 + T): the
  changes add up to at most the credit at t_1 plus what flowed in. A stream that changes
  once per decision may step by a_max T (0.03 m/s at 0.6 m/s^2 and 50 ms:
  examples/learned.npz steps by 0.0242 m/s at most, its first command from rest), a
  fade-in slower than a_max passes, and the governor's own changes ramp at a_max dt per
  tick (which the credit sustains).
- **Braking**: s_k is the discrete form of w^2 <= 2 a_e h for the component w = n_k . v
  toward edge k. Decelerating it by a_e dt per tick from w covers
  dt (w + (w - a_e dt) + ...) <= (w + a_e dt/2)^2 / (2 a_e) =: F(w), and
  F(w - a_e dt) = F(w) - w dt, so a velocity admitted at distance h is still admitted,
  braked by one tick, at h - w dt, and h never goes negative: the reference stops inside
  and never needs more than a_e <= a_max to do so. Two edges meet at a corner (normals
  n_1 . n_2 = c); braking both components by a_e dt takes |dv| = a_e dt sqrt(2 / (1 + c)),
  so a_e is at most a_max sqrt((1 + c_min) / 2) (a_max / sqrt(2) for the rectangle of two
  parallel feet), which keeps that inside the acceleration bound.

Why these numbers. The reference is not the CoM: the IP PID's closed loop from v_ref to
the CoM velocity, w^2 (K_P s + K_I) / (s + lam)^3 (:mod:`hoapstack.wholebody.ip_pid`,
lam = 8 s^-1), has a slow zero at K_I / K_P (about 2 s^-1), so the CoM lags a reference
that starts and overshoots one that stops; and the CoM of the pendulum x'' = w^2 (x - p)
decelerates at a
only with the ZMP a / w^2 ahead of it (w^2 = g / z, about 47 s^-2 at the crouched CoM
height). A CoM reference at rest near the edge therefore still needs the ZMP beyond it
to stop the CoM that overshoots it, and the controller keeps its objective ZMP
``zmp_inset`` (12 mm) inside the sole edge. The margin, 22 mm (the polygon reaches 47 mm
forward and back of the centre, 70 mm to the sides), is the 12 mm inset plus 10 mm for
that overshoot; the braking deceleration a_brake = 0.1 m/s^2 keeps the overshoot that
small (a_e / w^2 = 2 mm of ZMP lead). Measured on DART, lock-stepped, 0.2 m/s along psi
for the whole learned task, margin 25 mm: braking at 0.7 m/s^2 the CoM ran 25 mm past the
stopped reference and fell forward; at 0.2 m/s^2 it ran 25 mm past it sideways (the
reference slides along the edge it reached) and fell; at 0.1 m/s^2 it stayed within 5 mm
(forward) and stood. With the defaults (margin 22 mm), +0.2 m/s then -0.2 m/s: the true
CoM within x -13..30 mm, y 0..54 mm, standing; the reversal at the forward boundary puts
the measured ZMP on the toe edge for a moment (accelerating away from an edge needs the
ZMP beyond the CoM as well, and a_max is the same everywhere: a bound that shrinks near
the edges is not made). The learned punch's CoM reference comes within 27.5 mm of the toe
edge: a margin of 24 mm or more (at a_brake 0.1) clips it and its momentum drops, so the
margin cannot grow much without a slower law or a faster controller.

Position-mode references (the holds the robot node makes itself: before the task, a
stale stream, the stop) pass unchanged and re-anchor the governor at their position and
velocity; ``None`` (the controller's own start hold) passes unchanged. A velocity-mode
reference before any anchor, or with a non-finite velocity, is governed to rest.

Counters: ``ticks_clipped`` (ticks whose velocity was changed) and ``commands_clipped``
(commanded velocities, each distinct value counted once, that were changed at least once).
A governed velocity that passes unchanged is the same reference object, bit for bit.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from hoapstack.constants import TICK
from hoapstack.exceptions import HoapError
from hoapstack.wholebody.governor.admissible import brake, edge_bounds, nearest_admissible
from hoapstack.wholebody.references import ComReference
from hoapstack.wholebody.zmp import SupportPolygon

log = logging.getLogger(__name__)

class GovernorError(HoapError):
    """A governor that cannot be set up: bad bounds, or a margin that leaves no polygon."""


@dataclass(frozen=True, slots=True)
class GovernorConfig:
    """The governor's bounds (module docstring for why these numbers).

    Attributes:
        v_max: largest |v| [m/s] (the command bound of deploy/validate.py).
        a_max: largest acceleration [m/s^2] (the credit's inflow; at most a_max
            ``period`` at once).
        a_brake: the deceleration [m/s^2] the reference is braked with toward an edge
            (at most a_max sqrt((1 + c_min) / 2) is used, c_min of the polygon's corners).
        margin: the support polygon is shrunk by this much [m] for the reference.
        period: the decision period T [s] over which a step's acceleration is counted.
        dt: the tick [s].
    """

    v_max: float = 0.2
    a_max: float = 0.6
    a_brake: float = 0.1
    margin: float = 0.022
    period: float = 0.05
    dt: float = TICK

    def __post_init__(self) -> None:
        values = (self.v_max, self.a_max, self.a_brake, self.period, self.dt)
        if not all(math.isfinite(v) and v > 0 for v in values):
            raise GovernorError(f"governor bounds v_max, a_max, a_brake, period, dt must be "
                                f"finite and "
                                f"positive, got {values}")
        if not (math.isfinite(self.margin) and self.margin >= 0):
            raise GovernorError(f"governor margin must be finite and >= 0 m, got "
                                f"{self.margin!r}")


# The governor's state, one float array the compiled tick updates in place: [0:2] the
# reference x_i [m], [2:4] the velocity in force [m/s], [CREDIT] the acceleration credit
# c [m/s], [5:7] the last commanded velocity [m/s], [COMMAND_CLIPPED] 1.0 once that
# command was clipped, [ANCHORED] 1.0 once a position-mode reference placed the reference.
CREDIT, COMMAND_CLIPPED, ANCHORED, STATE_SIZE = 4, 7, 8, 9

PASSED, CLIPPED, NEW_CLIP = 0, 1, 2  # what the tick did (NEW_CLIP: a command's first clip)


class ReferenceGovernor:
    """Clips CoM velocity references to what keeps the reference stoppable inside the
    shrunk support polygon (module docstring).

    Args:
        config: the bounds.
    """

    def __init__(self, config: GovernorConfig = GovernorConfig()):
        self.config = config
        self.ticks_clipped = 0
        self.commands_clipped = 0
        self.unstoppable_ticks = 0  # ticks with no admissible velocity (braked instead)
        self.state = np.zeros(STATE_SIZE)
        self.state[CREDIT] = config.a_max * config.period  # at rest for long: full
        self.state[5:7] = np.nan
        self._polygon: SupportPolygon | None = None
        self._inner: SupportPolygon | None = None
        self._a_edge = 0.0
        self._no_edges = (np.zeros((0, 2)), np.zeros(0))

    # -- public ------------------------------------------------------------------------
    def govern(self, ref: ComReference | None,
               polygon: SupportPolygon | None) -> ComReference | None:
        """This tick's reference, governed (``ref`` itself when nothing is clipped).

        Args:
            ref: the reference the controller would track this tick.
            polygon: the support polygon (the controller's, fixed at its first frame).
        """
        if ref is None:
            return None
        if ref.mode != "velocity":
            cfg = self.config
            anchor_tick(np.asarray(ref.position, dtype=float),
                        np.asarray(ref.velocity, dtype=float), self.state, cfg.dt, cfg.a_max,
                        cfg.period)
            return ref
        normals, offsets = self._edges(polygon)
        cfg = self.config
        code, found = govern_tick(np.asarray(ref.velocity, dtype=float), self.state,
                                  cfg.v_max, cfg.a_max, cfg.period, self._a_edge, cfg.dt,
                                  normals, offsets)
        if code == PASSED:
            return ref
        self.ticks_clipped += 1
        self.commands_clipped += code == NEW_CLIP
        if not found:
            self.unstoppable_ticks += 1
            log.warning("reference governor: no admissible velocity; braking at a_max")
        return ComReference("velocity", ref.position, self.state[2:4].copy(), ref.acceleration)

    @property
    def position(self) -> np.ndarray | None:
        """The reference [m], (2,), for the next tick (None before an anchor)."""
        return self.state[0:2].copy() if self.state[ANCHORED] else None

    @property
    def velocity(self) -> np.ndarray:
        """The velocity in force [m/s], (2,)."""
        return self.state[2:4].copy()

    @property
    def inner(self) -> SupportPolygon | None:
        """The shrunk polygon the reference is kept in (None before the first velocity)."""
        return self._inner

    def summary(self) -> dict[str, int]:
        """The counters, for a run's summary."""
        return {"commands_clipped": self.commands_clipped, "ticks_clipped": self.ticks_clipped,
                "unstoppable_ticks": self.unstoppable_ticks}

    # -- internals ---------------------------------------------------------------------
    def _edges(self, polygon: SupportPolygon | None) -> tuple[np.ndarray, np.ndarray]:
        """The shrunk polygon's half-planes (made once per polygon; none without one)."""
        if polygon is None:
            return self._no_edges
        if polygon is not self._polygon:
            self._inner = shrink_checked(polygon, self.config.margin)
            self._a_edge = min(self.config.a_brake,
                               edge_deceleration(self._inner.normals, self.config.a_max))
            self._polygon = polygon
        inner = self._inner
        assert inner is not None
        return inner.normals, inner.offsets


def shrink_checked(polygon: SupportPolygon, margin: float) -> SupportPolygon:
    """The polygon shrunk by ``margin`` [m]; raises GovernorError when nothing is left."""
    inner = polygon.shrunk(margin)
    if margin > 0 and not all(polygon.margin(p) > margin * (1 - 1e-9) - 1e-12
                              for p in inner.vertices):
        raise GovernorError(f"a governor margin of {margin:g} m leaves no support polygon "
                            f"(the polygon is {np.ptp(polygon.vertices, axis=0)} m across)")
    d = np.roll(inner.vertices, -1, axis=0) - inner.vertices
    area = 0.5 * float(np.sum(inner.vertices[:, 0] * np.roll(inner.vertices[:, 1], -1)
                              - np.roll(inner.vertices[:, 0], -1) * inner.vertices[:, 1]))
    if area <= 0 or not np.all(np.linalg.norm(d, axis=1) > 0):
        raise GovernorError(f"a governor margin of {margin:g} m leaves no support polygon")
    return inner


def edge_deceleration(normals: np.ndarray, a_max: float) -> float:
    """a_e = a_max sqrt((1 + c_min) / 2), c_min the smallest n_k . n_{k+1} of adjacent
    edges: braking two edges' components at once by a_e dt takes at most a_max dt."""
    c = np.einsum("ij,ij->i", normals, np.roll(normals, -1, axis=0))
    c_min = float(min(c.min(), 1.0))
    if c_min <= -1.0 + 1e-6:
        raise GovernorError("a support polygon with a corner sharper than the governor can "
                            "brake in")
    return a_max * math.sqrt((1.0 + c_min) / 2.0)


@njit(cache=True)
def govern_tick(v_c: np.ndarray, state: np.ndarray, v_max: float, a_max: float,
                period: float, a_edge: float, dt: float, normals: np.ndarray,
                offsets: np.ndarray) -> tuple[int, bool]:
    """One tick of :meth:`ReferenceGovernor.govern` on a velocity v_c [m/s], (2,), and the
    state array (updated in place: the velocity in force, the reference moved by v dt,
    the credit): PASSED, CLIPPED or NEW_CLIP, and whether an admissible velocity existed
    (else the velocity in force was braked by the credit c along itself).

    Unanchored, or v_c not finite: the target is rest, with no edges."""
    v_prev = state[2:4].copy()
    r_acc = min(state[CREDIT] + a_max * dt, a_max * period)  # this tick's credit
    finite = math.isfinite(v_c[0]) and math.isfinite(v_c[1])
    if state[ANCHORED] and finite and len(offsets):
        target = v_c
        s = edge_bounds(normals, offsets, state[0], state[1], a_edge, dt)
        v, found = nearest_admissible(target, v_prev, v_max, r_acc, normals, s)
    else:
        target = v_c if finite and state[ANCHORED] else np.zeros(2)
        v, found = nearest_admissible(target, v_prev, v_max, r_acc, np.zeros((0, 2)),
                                      np.zeros(0))
    if not found:
        v = brake(v_prev, r_acc)
    clipped = not (finite and v[0] == v_c[0] and v[1] == v_c[1])
    new_command = not (state[5] == v_c[0] and state[6] == v_c[1])
    if new_command:
        state[5], state[6], state[COMMAND_CLIPPED] = v_c[0], v_c[1], 0.0
    code = PASSED
    if clipped:
        code = CLIPPED if state[COMMAND_CLIPPED] else NEW_CLIP
        state[COMMAND_CLIPPED] = 1.0
    _advance(v, state, dt, a_max, period)
    return code, found


@njit(cache=True)
def anchor_tick(position: np.ndarray, velocity: np.ndarray, state: np.ndarray,
                dt: float, a_max: float, period: float) -> None:
    """A position-mode reference this tick: the governor's reference is its position, the
    velocity in force its velocity (then moved by one tick); the next velocity is a new
    command."""
    state[0], state[1] = position[0], position[1]
    state[ANCHORED] = 1.0
    state[5] = state[6] = np.nan
    _advance(velocity, state, dt, a_max, period)


@njit(cache=True)
def _advance(v: np.ndarray, state: np.ndarray, dt: float, a_max: float,
             period: float) -> None:
    """The velocity in force is v: the credit (its inflow, less the change), and the
    reference integrated by one tick."""
    credit = min(state[CREDIT] + a_max * dt, a_max * period)
    state[CREDIT] = max(credit - math.hypot(v[0] - state[2], v[1] - state[3]), 0.0)
    state[2], state[3] = v[0], v[1]
    state[0] += v[0] * dt
    state[1] += v[1] * dt


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernels before a controller's loop."""
    z = np.zeros(2)
    polygon = SupportPolygon(np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]))
    for normals, offsets in ((np.zeros((0, 2)), np.zeros(0)), (polygon.normals, polygon.offsets)):
        state = np.zeros(STATE_SIZE)
        anchor_tick(z, z, state, 1e-3, 1.0, 0.05)
        govern_tick(np.ones(2), state, 1.0, 1.0, 0.05, 0.7, 1e-3, normals, offsets)
