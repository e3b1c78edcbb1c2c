"""The settled t = 0 state of a world, kept per process so the next configure skips the settle.

Every configure of the same robot, configuration and start posture settles to the same
state: DART is deterministic, and the settle (``Simulation._settle``: 150 ticks of servo
hold, 750 physics steps, about 70 ms) starts from the same built world each time. A
training run configures one world per episode, so the settle is about 4 % of its time.
The world that settles is restored too (its collision detector rebuilt), so it runs on
exactly as every later restored one does.

:class:`SettledState` is what the settle leaves behind that the next tick reads: every
skeleton's positions and velocities, the last tick's mean constraint forces (the sole
sensors' t = 0 reading) and the bodies in collision after the last step (DART's collision
result, which a restored world has not computed yet). Restoring it into a freshly built
world gives the same run bit for bit (tests/hal/dart/test_settled.py holds that with
``state_hash``). Only the explicit servo is cached: the implicit one keeps its own spring
state.

The key is the URDF file (path, size and modification time), the model's error, the
configuration's ``repr`` (frozen dataclasses: their values) and the start posture's bytes; the last
:data:`CAPACITY` keys are kept.
"""

from __future__ import annotations

import os
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import numpy as np

CAPACITY = 8  # settled states kept per process (one per configuration a run uses)


@dataclass(frozen=True, slots=True)
class SettledState:
    """Every skeleton's (positions, velocities), the mean constraint forces tau_c of the
    last settle tick [N, N m] and the names of the bodies then in collision."""

    skeletons: tuple[tuple[np.ndarray, np.ndarray], ...]
    tau_c: np.ndarray
    colliding: frozenset[str]

    @classmethod
    def take(cls, world: Any, tau_c: np.ndarray, colliding: frozenset[str]) -> SettledState:
        skeletons = tuple((world.getSkeleton(k).getPositions().copy(),
                           world.getSkeleton(k).getVelocities().copy())
                          for k in range(world.getNumSkeletons()))
        return cls(skeletons, tau_c.copy(), colliding)

    def restore(self, world: Any, tau_c: np.ndarray) -> None:
        """Put the state into a world built like the one it was taken from (or into that
        world itself: the settling world restores too, so both run alike)."""
        if world.getNumSkeletons() != len(self.skeletons):
            raise ValueError(f"settled state of {len(self.skeletons)} skeletons, the world "
                             f"has {world.getNumSkeletons()}")
        for k, (q, dq) in enumerate(self.skeletons):
            skeleton = world.getSkeleton(k)
            skeleton.setPositions(q)
            skeleton.setVelocities(dq)
        # the collision detector's broad phase is a tree updated as the bodies move, so its
        # pair order (and with it the contact LCP's row order, last bits) depends on the
        # history: a new detector builds it from this state alone, in either world
        solver = world.getConstraintSolver()
        solver.setCollisionDetector(type(solver.getCollisionDetector())())
        tau_c[:] = self.tau_c


_CACHE: OrderedDict[tuple, SettledState] = OrderedDict()


def key(urdf_path: os.PathLike | str, model_error: object, config: object,
        q0: np.ndarray) -> tuple:
    """What a settled state depends on: the URDF file, the model's error (it places the
    start posture's base), the configuration, the posture."""
    stat = os.stat(urdf_path)
    return (os.fspath(urdf_path), stat.st_size, stat.st_mtime_ns, repr(model_error),
            repr(config), np.asarray(q0, dtype=float).tobytes())


def lookup(k: tuple) -> SettledState | None:
    """The settled state kept for key ``k``, or None."""
    state = _CACHE.get(k)
    if state is not None:
        _CACHE.move_to_end(k)
    return state


def keep(k: tuple, state: SettledState) -> None:
    """Keep ``state`` for key ``k``, dropping the least recently used beyond CAPACITY."""
    _CACHE[k] = state
    _CACHE.move_to_end(k)
    while len(_CACHE) > CAPACITY:
        _CACHE.popitem(last=False)


def clear() -> None:
    """Forget every settled state (tests that time or compare the settle itself)."""
    _CACHE.clear()
