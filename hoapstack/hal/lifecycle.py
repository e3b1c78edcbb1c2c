"""Backend lifecycle states (after ros2_control's hardware components).

::

    UNCONFIGURED --configure--> INACTIVE --activate--> ACTIVE
         ^                         ^   <--deactivate--   |
         |                         |                     |
         +------- reset --- ERROR <------ any fault -----+
    any --close--> FINALIZED

INACTIVE: connected, state readable, servos off (or holding). ACTIVE: servos
on, commands accepted. ERROR: a fault happened; the robot side holds or damps,
``error_reason`` says why, and only ``reset`` (back to UNCONFIGURED) or
``close`` leave it.
"""

from __future__ import annotations

from enum import Enum


class State(Enum):
    UNCONFIGURED = "unconfigured"
    INACTIVE = "inactive"
    ACTIVE = "active"
    ERROR = "error"
    FINALIZED = "finalized"


READABLE = (State.INACTIVE, State.ACTIVE, State.ERROR)
