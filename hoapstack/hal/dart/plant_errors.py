"""Plant errors: the simulated robot differs from the URDF, the controller's model does not.

For the sim-to-real direction (``--plant-error``): the DART robot gets perturbed link
masses or centres of mass (:mod:`hoapstack.model_errors`: the perturbations, their formula
and the presets) while the controller keeps the nominal :class:`~hoapstack.model.Hoap2Model`.
The paper's own experiment is the other way round, the controller's model wrong
(``--model-error``, ``Hoap2Model(error=...)``).
"""

from __future__ import annotations

import numpy as np

from hoapstack.hal.exceptions import HalError
from hoapstack.model_errors import (
    PRESETS,
    LinkPerturbation,
    PerturbationError,
    preset,
    resolve,
)

__all__ = ["PRESETS", "LinkPerturbation", "PerturbationError", "PlantError",
           "apply_to_skeleton", "preset", "resolve"]


class PlantError(PerturbationError, HalError):
    """A plant error the simulated robot cannot take (a link it lacks): a backend error."""


def apply_to_skeleton(skeleton, perturbations) -> None:
    """Perturb the DART skeleton's links in place."""
    for p in resolve(perturbations):
        body = skeleton.getBodyNode(p.link)
        if body is None:
            names = [skeleton.getBodyNode(i).getName() for i in range(skeleton.getNumBodyNodes())]
            raise PlantError(f"no link {p.link!r} to perturb; valid: {', '.join(names)}")
        inertia = body.getInertia()
        inertia.setMass(inertia.getMass() * p.mass_scale)
        inertia.setMoment(np.asarray(inertia.getMoment()) * p.mass_scale)
        inertia.setLocalCOM(np.asarray(inertia.getLocalCOM()) + np.asarray(p.com_shift))
        body.setInertia(inertia)
