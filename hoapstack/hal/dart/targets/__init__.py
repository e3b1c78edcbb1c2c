"""What the fist punches in the DART world: the ball (default) or the toy car.

Both are their own skeletons struck through the same fist contact (:mod:`.contact`); the
ball (:mod:`.ball`) sits on a stand, the car (:mod:`.car`) rolls on a table where the ball
would stand. :func:`add_target` adds the one a :class:`~hoapstack.hal.dart.world.DartConfig`
names. Each target offers ``skeleton``, ``body``, ``contact``, ``mass``, ``name``,
``state_from(q, dq)`` (world position and velocity from its fetched coordinates),
``apply_forces()`` (its own forces on each physics step) and ``place(position, velocity)``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hoapstack.hal.dart.targets.ball import BallConfig, SimulatedBall, add_ball
from hoapstack.hal.dart.targets.car import CarConfig, SimulatedCar, add_car

TARGETS = ("ball", "car")

__all__ = ["TARGETS", "BallConfig", "CarConfig", "SimulatedBall", "SimulatedCar", "Target",
           "add_target"]

Target = SimulatedBall | SimulatedCar


def add_target(world: Any, kind: str, ball: BallConfig, car: CarConfig, forearm: Any,
               fist_offset: np.ndarray) -> Target:
    """Add the ``kind`` of target ("ball" or "car") to ``world``, struck by the fist at
    ``fist_offset`` [m] in the ``forearm`` body's frame; the car stands where ``ball`` would."""
    if kind == "car":
        return add_car(world, car, ball, forearm, fist_offset)
    if kind == "ball":
        return add_ball(world, ball, forearm, fist_offset)
    raise ValueError(f"unknown target {kind!r}; valid: {', '.join(TARGETS)}")
