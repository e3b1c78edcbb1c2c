"""The controllers a run can use, by name: one table of ``name -> "module:factory"``.

Example::

    from hoapstack.runtime.controllers import ControllerOptions, make_controller
    law = make_controller("wholebody", backend, ControllerOptions(punch=True, duration=3.0))

A factory is called as ``factory(backend, options)`` on an active backend and returns
the ``frame -> JointCommand`` callable of :func:`~hoapstack.runtime.loop.run_loop`.
Entries are strings so that listing the names imports no controller.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any

from hoapstack.exceptions import HoapError

CONTROLLERS: dict[str, str] = {
    "hold": "hoapstack.runtime.loop:joint_hold",
    "wholebody": "hoapstack.runtime.scenario:make_sim_controller",
}


class UnknownController(HoapError):
    """A controller name that is not in :data:`CONTROLLERS`."""


@dataclass(frozen=True, slots=True)
class ControllerOptions:
    """What a run asks of its controller ([s], [N s]).

    Attributes:
        duration: the run's length [s] (sizes the whole-body run's log).
        com_ref: CoM reference, ``hold | step:SIZE_M[:T0_S] | sine:AMP_M:FREQ_HZ[:T0_S]``.
        push: impulse of a torso push [N s], None for no push.
        push_dir: "x" or "y".
        push_at: push time [s].
        punch: run the right-arm punch at the ball.
        model_error: the whole-body controller's model error (a
            :mod:`hoapstack.model_errors` preset; "nominal": the backend's model).
    """

    duration: float = 10.0
    com_ref: str = "hold"
    push: float | None = None
    push_dir: str = "x"
    push_at: float = 1.0
    punch: bool = False
    model_error: str = "nominal"


def make_controller(name: str, backend: Any, options: ControllerOptions) -> Any:
    """The control law ``name`` for an active ``backend``."""
    try:
        target = CONTROLLERS[name]
    except KeyError:
        raise UnknownController(f"unknown controller {name!r}; valid: "
                                f"{', '.join(CONTROLLERS)}") from None
    module, _, attr = target.partition(":")
    return getattr(importlib.import_module(module), attr)(backend, options)
