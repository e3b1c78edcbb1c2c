"""Errors of the hardware abstraction layer."""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING

from hoapstack.exceptions import HoapError

if TYPE_CHECKING:
    from hoapstack.hal.lifecycle import State


class HalError(HoapError):
    """Root of HAL errors."""


class LifecycleError(HalError):
    """An operation the backend's lifecycle state does not allow (e.g. write before activate).

    Attributes:
        operation: what was attempted.
        state: the state the backend was in.
        allowed: the states in which the operation is allowed.
    """

    def __init__(self, operation: str, state: State, allowed: Iterable[State]) -> None:
        self.operation, self.state, self.allowed = operation, state, tuple(allowed)
        names = ", ".join(s.name for s in self.allowed)
        super().__init__(f"cannot {operation} in state {state.name}; allowed in: {names}")


class CommandError(HalError):
    """A malformed joint command: wrong length or a non-finite value.

    Attributes:
        field: "q_target" or "dq_ff".
        joint: the first offending joint's name, when one is to blame.
    """

    def __init__(self, message: str, field: str, joint: str | None = None) -> None:
        self.field, self.joint = field, joint
        super().__init__(message)


class BackendFault(HalError):
    """The backend entered its error state; ``reason`` says why."""

    def __init__(self, reason: str) -> None:
        self.reason = reason
        super().__init__(reason)


class SimulationDiverged(HalError):
    """The simulated state became non-finite or exploded.

    Attributes:
        what: the joint or body to blame ("r_knee", "torso", "ball").
        quantity: what went wrong ("position", "velocity", "height").
        value: the offending value.
        t: simulated time [s].
    """

    def __init__(self, what: str, quantity: str, value: float, t: float) -> None:
        self.what, self.quantity, self.value, self.t = what, quantity, value, t
        super().__init__(f"simulation diverged at t = {t:.4f} s: {quantity} of {what!r} "
                         f"is {value:g}")


class UnknownBackend(HalError, KeyError):
    """A backend name the registry does not know; ``valid`` lists the known ones."""

    def __init__(self, name: str, valid: Iterable[str]) -> None:
        self.name, self.valid = name, tuple(valid)
        super().__init__(f"unknown backend {name!r}; valid: {', '.join(self.valid)}")

    def __str__(self) -> str:  # KeyError would quote the whole message
        return str(self.args[0])
