"""What a backend can do beyond the contract, declared: one small ABC per capability.

Example::

    from hoapstack.hal.capabilities import Pushable, require
    require(backend, Pushable, "be pushed").push(force, 0.1)

The :class:`~hoapstack.hal.backend.Backend` contract is what every controller needs
(frames in, commands out, ground truth in ``SensorFrame.truth`` when the backend has
it). Experiments need more from a simulator: to push the robot, to place the ball and
read its mass, the posture it was built in, counts of servo torque saturations and of
late ticks; a runner needs to know when the wire drops the feed-forward velocity, and
a recorder whether the loop may wait for it.
A backend that offers one of these lists the ABC among its bases and
implements its methods; callers test ``isinstance(backend, Pushable)`` (or call
:func:`require`) instead of probing attributes, so a missing capability is a one-line
error naming it rather than an ``AttributeError`` mid-run.
"""

from __future__ import annotations

import abc
from collections.abc import Sequence
from typing import Any

import numpy as np

from hoapstack.hal.exceptions import HalError


class MissingCapability(HalError):
    """A backend lacks a capability the caller needs (the message names both)."""


class StartPosture(abc.ABC):
    """The joint angles the robot was built or started in."""

    @abc.abstractmethod
    def start_posture(self) -> np.ndarray:
        """Start angles [rad], (21,), read-only; valid once configured."""


class Pushable(abc.ABC):
    """An external force can be applied to a body (simulation)."""

    @abc.abstractmethod
    def push(self, force: Sequence[float] | np.ndarray, duration: float,
             body: str = "torso") -> None:
        """Apply a constant world-frame ``force`` [N], (3,), at ``body`` for ``duration`` [s].

        The impulse is :math:`J = F \\, \\Delta t` [N s].
        """


class HasBall(abc.ABC):
    """A ball to punch: placed from plain numbers, its state settable, its mass known.

    Its state (position, velocity) is reported in ``SensorFrame.truth``.
    """

    @classmethod
    @abc.abstractmethod
    def ball_fields(cls, position: Sequence[float], radius: float) -> dict[str, Any]:
        """Config fields that put a ball of ``radius`` [m] at rest at ``position`` [m], (3,)."""

    @abc.abstractmethod
    def ball_mass(self) -> float:
        """The ball's mass [kg]."""

    @abc.abstractmethod
    def set_ball_state(self, position: Sequence[float],
                       velocity: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        """Place the ball at ``position`` [m] moving at ``velocity`` [m/s]."""


class ServoStatistics(abc.ABC):
    """The servo model counts the ticks on which a joint's torque saturated."""

    @abc.abstractmethod
    def torque_saturations(self) -> int:
        """Saturated (tick, joint) pairs since activation."""


class Paced(abc.ABC):
    """The backend can pace ticks to the wall clock and counts the ticks that overran."""

    @abc.abstractmethod
    def late_tick_count(self) -> int:
        """Paced ticks whose work overran the 1 ms period."""


class LockStepped(abc.ABC):
    """Time stands still between ticks: the robot moves only in ``step()``, which nothing
    paces to the wall clock (a simulation), so a loop may wait between ticks, e.g. for its
    recorder, and change nothing the robot does. A real robot is never lock-stepped: its
    servos and its watchdog run on in the meantime."""

    @abc.abstractmethod
    def lock_stepped(self) -> bool:
        """True while ``step()`` is not paced to the wall clock."""


class PositionOnly(abc.ABC):
    """The backend's wire carries joint positions only: ``JointCommand.dq_ff`` is dropped.

    A runner that wants the feed-forward's effect folds it into the targets it sends,
    q_t + lead q'_ff with lead = k_d/k_p of the servos: the PD torque
    k_p (q_t + lead q'_ff - q) - k_d q' equals k_p (q_t - q) + k_d (q'_ff - q'), what a
    servo taking q'_ff would apply (:class:`~hoapstack.runtime.sequence.RobotSequence`).
    """

    @abc.abstractmethod
    def feed_forward_lead(self) -> float:
        """k_d/k_p of the servos behind the wire [s] (0: fold nothing)."""


def feed_forward_lead(backend: Any) -> float:
    """The lead [s] to fold into ``backend``'s targets: its own when it is
    :class:`PositionOnly`, else 0 (the backend takes the feed-forward velocity itself)."""
    return float(backend.feed_forward_lead()) if isinstance(backend, PositionOnly) else 0.0


def lock_stepped(backend: Any) -> bool:
    """Whether a loop may wait between ``backend``'s ticks (:class:`LockStepped`)."""
    return isinstance(backend, LockStepped) and bool(backend.lock_stepped())


def require(backend: Any, capability: type, doing: str) -> Any:
    """``backend`` as a ``capability``, or a :class:`MissingCapability` naming it.

    Args:
        backend: a backend instance.
        capability: one of the ABCs of this module.
        doing: what the caller needs, as a verb phrase ("be pushed", "hold a ball").
    """
    if not isinstance(backend, capability):
        raise MissingCapability(f"backend {getattr(backend, 'name', type(backend).__name__)!r} "
                                f"cannot {doing} (it is not {capability.__name__})")
    return backend


def require_class(cls: type, capability: type, name: str, doing: str) -> Any:
    """Like :func:`require` for a backend class registered under ``name``."""
    if not (isinstance(cls, type) and issubclass(cls, capability)):
        raise MissingCapability(f"backend {name!r} cannot {doing} "
                                f"(it is not {capability.__name__})")
    return cls
