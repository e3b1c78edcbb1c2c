"""The reference governor (:mod:`.governor`) and its compiled search (:mod:`.admissible`)."""

from hoapstack.wholebody.governor.admissible import (
    admissible,
    brake,
    edge_bounds,
    nearest_admissible,
)
from hoapstack.wholebody.governor.governor import (
    GovernorConfig,
    GovernorError,
    ReferenceGovernor,
    warm_up,
)

__all__ = ["GovernorConfig", "GovernorError", "ReferenceGovernor", "admissible", "brake",
           "edge_bounds", "nearest_admissible", "warm_up"]
