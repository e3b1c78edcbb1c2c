"""Hardware abstraction: one backend contract, simulated and real robots behind it."""

from hoapstack.hal.backend import Backend
from hoapstack.hal.clamps import ClampCounts, SafetyClamp
from hoapstack.hal.exceptions import BackendFault, CommandError, HalError, LifecycleError
from hoapstack.hal.lifecycle import State
from hoapstack.hal.types import GroundTruth, Health, JointCommand, SensorFrame

__all__ = [
    "Backend", "BackendFault", "ClampCounts", "CommandError", "GroundTruth", "HalError", "Health",
    "JointCommand", "LifecycleError", "SafetyClamp", "SensorFrame", "State",
]
