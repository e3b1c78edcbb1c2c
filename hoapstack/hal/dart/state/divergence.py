"""Divergence checks on the state at the end of each tick.

A simulated state has diverged when it is not finite, when a joint turns
faster than ``max_joint_speed`` or when the torso or the punch target (ball, car) moves faster
than ``max_body_speed``:

.. math::

    x \\notin \\mathbb{R}^n, \\qquad \\max_i |\\dot q_i| > \\dot q_{max}, \\qquad
    \\lVert v \\rVert > v_{max}

Each raises :class:`~hoapstack.hal.exceptions.SimulationDiverged` naming the
joint or body. Every tick first asks the compiled :func:`diverged` whether any of them
holds (one call); only then does :func:`check` look for which, in numpy. DART 6.20
itself survives a NaN state (it logs warnings and zeroes the non-finite accelerations;
tests/hal/dart/test_backend.py sets a NaN joint velocity), and the backend stops stepping
DART once a check fails.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from numba import njit

from hoapstack.hal.dart.state.tick import TickState
from hoapstack.hal.exceptions import SimulationDiverged


@njit(cache=True)
def diverged(p: np.ndarray, v: np.ndarray, dq: np.ndarray, target_p: np.ndarray,
             target_v: np.ndarray, max_joint_speed: float, max_body_speed: float) -> bool:
    """Whether any check of the module docstring fails: p, v not finite, max |q'_i| above
    ``max_joint_speed``, |v_torso| = |v[3:6]| or |v_target| above ``max_body_speed``, or
    the target not finite (empty target arrays: no target)."""
    if not (np.isfinite(p).all() and np.isfinite(v).all()):
        return True
    if np.abs(dq).max() > max_joint_speed or np.linalg.norm(v[3:6]) > max_body_speed:
        return True
    if len(target_v) and not (np.isfinite(target_p).all() and np.isfinite(target_v).all()):
        return True
    return bool(len(target_v) > 0 and np.linalg.norm(target_v) > max_body_speed)


_NONE = np.zeros(0)


def warm_up() -> None:
    """Compile (or load from numba's cache) :func:`diverged`."""
    z = np.zeros(3)
    z.setflags(write=False)  # the fetched state's arrays are read-only
    diverged(np.zeros(6), np.zeros(6), z, z, z, 1.0, 1.0)
    diverged(np.zeros(6), np.zeros(6), z, _NONE, _NONE, 1.0, 1.0)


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
    target_p, target_v = state.target if state.target is not None else (_NONE, _NONE)
    if not diverged(p, v, state.dq, target_p, target_v, max_joint_speed, max_body_speed):
        return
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
