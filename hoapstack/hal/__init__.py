"""Hardware abstraction: one backend contract, simulated and real robots behind it.

Example::

    from hoapstack.hal import JointCommand
    from hoapstack.hal.registry import make_backend

    with make_backend("mock") as robot:      # configure; close on exit
        robot.activate()
        frame = robot.read()
        robot.write(JointCommand(frame.q))
        robot.step()

This package re-exports the contract: :class:`Backend` and its frozen
:class:`BackendConfig`, the lifecycle :class:`State`, the values that cross the
boundary (:class:`SensorFrame`, :class:`JointCommand`, :class:`GroundTruth`,
:class:`Health`), the safety clamps and the errors. The backends themselves
(``hal.mock``, ``hal.dart``, ``hal.serial``) are reached through
:mod:`hoapstack.hal.registry`, so importing the contract never imports DART.
"""

from hoapstack.hal.backend import Backend
from hoapstack.hal.clamps import ClampCounts, SafetyClamp
from hoapstack.hal.config import BackendConfig
from hoapstack.hal.exceptions import (
    BackendFault,
    CommandError,
    HalError,
    LifecycleError,
    SimulationDiverged,
    UnknownBackend,
)
from hoapstack.hal.lifecycle import READABLE, State
from hoapstack.hal.types import SOLE_FORCE_ORDER, GroundTruth, Health, JointCommand, SensorFrame

__all__ = [
    "READABLE", "SOLE_FORCE_ORDER", "Backend", "BackendConfig", "BackendFault", "ClampCounts",
    "CommandError", "GroundTruth", "HalError", "Health", "JointCommand", "LifecycleError",
    "SafetyClamp", "SensorFrame", "SimulationDiverged", "State", "UnknownBackend",
]
