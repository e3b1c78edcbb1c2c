"""Divergence checks on the state at the end of each tick.

A simulated state has diverged when it is not finite, when a joint turns
faster than ``max_joint_speed`` or when the torso or the punch target (ball, car) moves faster
than ``max_body_speed``:

.. math::

    x \\notin \\mathbb{R}^n, \\qquad \\max_i |\\dot q_i| > \\dot q_{max}, \\qquad
    \\lVert v \\rVert > v_{max}

Each raises :class:`~hoapstack.hal.exceptions.SimulationDiverged` naming the
joint or body. DART 6.20 itself survives a NaN state (it logs warnings and
zeroes the non-finite accelerations; tests/hal/dart/test_backend.py sets a NaN
joint velocity), and the backend stops stepping DART once a check fails.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from hoapstack.hal.dart.tick import TickState
from hoapstack.hal.exceptions import SimulationDiverged


def check(state: TickState, t: float, *, max_joint_speed: float, max_body_speed: float,
          joint_names: Sequence[str], dof_name: Callable[[int], str],
          target_name: str = "ball") -> None:
    """Raise SimulationDiverged for the first non-finite or exploding joint or body.

    Args:
        state: the state at the end of the tick.
        t: the tick's end [s].
        max_joint_speed: joint speed limit [rad/s].
        max_body_speed: torso and target speed limit [m/s].
        joint_names: the model's joint names, in the order of ``state.dq``.
        dof_name: the joint or body owning a DART DOF index.
        target_name: what the target is called in the message ("ball", "car").
    """
    p, v = state.positions, state.velocities
    finite = np.isfinite(p) & np.isfinite(v)
    if not finite.all():
        bad = int(np.flatnonzero(~finite)[0])
        value = p[bad] if not np.isfinite(p[bad]) else v[bad]
        raise SimulationDiverged(dof_name(bad), "state", float(value), t)
    speeds = np.abs(state.dq)
    if speeds.max() > max_joint_speed:
        worst = int(np.argmax(speeds))
        raise SimulationDiverged(joint_names[worst], "velocity", float(state.dq[worst]), t)
    torso_speed = float(np.linalg.norm(v[3:6]))  # the root's linear velocity
    if torso_speed > max_body_speed:
        raise SimulationDiverged("torso", "speed", torso_speed, t)
    if state.target is not None:
        position, velocity = state.target
        speed = float(np.linalg.norm(velocity))
        if not (math.isfinite(speed) and np.isfinite(position).all()):
            raise SimulationDiverged(target_name, "state", float("nan"), t)
        if speed > max_body_speed:
            raise SimulationDiverged(target_name, "speed", speed, t)
