"""A whole joint trajectory, policy -> robot, in chunks; its checks before anything moves.

``--mode joint-trajectory`` sends the nominal run's joint targets (1 per 1 ms tick, 21
joints, canonical order) once, and the robot node plays them without the whole-body
controller. A run of 1.9 s is 1900 x 21 float64 = 319 kB, so it travels as
:class:`JointTrajectoryChunk` messages of at most :data:`CHUNK_TICKS` ticks (34 kB).

The robot pulls it rather than the policy pushing it: the policy node serves a Zenoh
queryable on ``hoap/<id>/cmd/joint_trajectory`` (declared before its liveliness token),
the robot ``get``s it when it is about to start. No race between a put and the robot's
subscription, a restarted robot gets it again, and with no trajectory served the ``get``
ends at once (0.3 ms measured on loopback).

:func:`check_trajectory` is the one check, run by the policy before serving and by the
robot on receipt: every target inside its joint's position limits and every step within
its speed limit, else :class:`TrajectoryRefused` naming the joint and the tick.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hoapstack.constants import TICK
from hoapstack.deploy.errors import PayloadRejected, Reject
from hoapstack.deploy.messages import N_JOINTS
from hoapstack.deploy.schema import Message, wire
from hoapstack.exceptions import HoapError

CHUNK_TICKS = 200
"""Ticks per chunk: 200 x 21 float64 = 33.6 kB, one Zenoh reply each."""

MAX_TICKS = 60_000
"""Longest trajectory accepted [ticks] (60 s): bounds what a robot node will store."""


class TrajectoryRefused(HoapError):
    """A joint trajectory that must not be played (limit, speed, gap or size), one line."""


def trajectory_key(prefix: str) -> str:
    """The trajectory's key under a robot's key prefix (``Keys(robot_id).prefix``)."""
    return f"{prefix}/cmd/joint_trajectory"


@dataclass(frozen=True)
class JointTrajectoryChunk(Message):
    """Part of a joint trajectory, a reply on ``hoap/<id>/cmd/joint_trajectory``."""

    NAME = "hoapstack_msgs/msg/JointTrajectoryChunk"
    MAX_SEQUENCE = CHUNK_TICKS * N_JOINTS

    trajectory_id: int = wire("uint32", "the sender's id of this trajectory")
    index: int = wire("uint32", "this chunk, 0 .. count - 1")
    count: int = wire("uint32", "chunks in the trajectory")
    ticks: int = wire("uint32", "ticks in the whole trajectory")
    first_tick: int = wire("uint64", "tick (1 ms) of this chunk's first row")
    positions: tuple[float, ...] = wire(
        "float64[]", "[rad] joint targets, rows of 21 (canonical order), one row per tick")


def chunks(robot_id: str, q_target: np.ndarray, trajectory_id: int = 1,
           stamp: float = 0.0) -> list[JointTrajectoryChunk]:
    """Split a (ticks, 21) trajectory [rad] into chunks (seq = index + 1)."""
    q = np.asarray(q_target, dtype=float)
    n = len(q)
    count = max(1, -(-n // CHUNK_TICKS))
    return [JointTrajectoryChunk(robot_id, i + 1, stamp, trajectory_id=trajectory_id, index=i,
                                 count=count, ticks=n, first_tick=i * CHUNK_TICKS,
                                 positions=tuple(q[i * CHUNK_TICKS:(i + 1) * CHUNK_TICKS].ravel()))
            for i in range(count)]


def assemble(parts: list[JointTrajectoryChunk]) -> np.ndarray:
    """The (ticks, 21) trajectory [rad] from its chunks, in any order.

    Raises:
        PayloadRejected: chunks missing, of several trajectories, or inconsistent.
    """
    if not parts:
        raise PayloadRejected(Reject.SIZE, "no trajectory chunk received")
    head = parts[0]
    by_index = {}
    for c in parts:
        if (c.trajectory_id, c.count, c.ticks) != (head.trajectory_id, head.count, head.ticks):
            raise PayloadRejected(Reject.BOUNDS, "chunks of different trajectories")
        n_rows, rest = divmod(len(c.positions), N_JOINTS)
        want = min(CHUNK_TICKS, c.ticks - c.index * CHUNK_TICKS)
        if rest or n_rows != want or c.first_tick != c.index * CHUNK_TICKS or c.index >= c.count:
            raise PayloadRejected(Reject.BOUNDS, f"chunk {c.index} of {c.count}: {n_rows} rows at "
                                                 f"tick {c.first_tick}, expected {want}")
        by_index[c.index] = c
    if head.ticks > MAX_TICKS or head.count != -(-head.ticks // CHUNK_TICKS):
        raise PayloadRejected(Reject.BOUNDS, f"{head.ticks} ticks in {head.count} chunks "
                                             f"(at most {MAX_TICKS} ticks)")
    missing = sorted(set(range(head.count)) - set(by_index))
    if missing:
        raise PayloadRejected(Reject.TRUNCATED, f"chunks {missing[:5]} of {head.count} missing")
    rows = [np.asarray(by_index[i].positions).reshape(-1, N_JOINTS) for i in range(head.count)]
    return np.concatenate(rows)


def check_trajectory(q: np.ndarray, names: tuple[str, ...], lower: np.ndarray,
                     upper: np.ndarray, speed: np.ndarray, start: np.ndarray | None = None,
                     start_tolerance: float = 0.05) -> None:
    """Refuse a trajectory that leaves a joint's limits or moves it too fast.

    Args:
        q: (ticks, 21) targets [rad], one row per tick.
        names: joint names (canonical order), for the message.
        lower, upper: position limits [rad]; speed: speed limits [rad/s].
        start: the measured posture [rad] the first row must be near (robot side).
        start_tolerance: how far from ``start`` the first row may be [rad].

    Raises:
        TrajectoryRefused: naming the first offending joint and tick.
    """
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != len(names) or not 0 < len(q) <= MAX_TICKS:
        raise TrajectoryRefused(f"joint trajectory of shape {q.shape}: expected (1..{MAX_TICKS}, "
                                f"{len(names)})")
    eps = 1e-9  # the recorded targets were clamped to the limits: allow their rounding
    out = (q < lower - eps) | (q > upper + eps)
    if out.any():
        k, j = np.argwhere(out)[0]
        raise TrajectoryRefused(f"joint trajectory refused: joint {names[j]!r} at tick {k} is "
                                f"{q[k, j]:.4f} rad, outside its limits [{lower[j]:.4f}, "
                                f"{upper[j]:.4f}] rad")
    rate = np.abs(np.diff(q, axis=0)) / TICK
    fast = rate > speed * (1 + 1e-6) + eps
    if fast.any():
        k, j = np.argwhere(fast)[0]
        raise TrajectoryRefused(f"joint trajectory refused: joint {names[j]!r} at tick {k + 1} "
                                f"moves at {rate[k, j]:.3f} rad/s, above its limit "
                                f"{speed[j]:.3f} rad/s")
    if start is not None:
        gap = np.abs(q[0] - np.asarray(start, dtype=float))
        if gap.max() > start_tolerance:
            j = int(np.argmax(gap))
            raise TrajectoryRefused(f"joint trajectory refused: joint {names[j]!r} at tick 0 is "
                                    f"{gap[j]:.4f} rad from where it stands (at most "
                                    f"{start_tolerance:g} rad)")
