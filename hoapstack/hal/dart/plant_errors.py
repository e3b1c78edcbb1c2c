"""Model error injection: the simulated robot differs from the controller's nominal model.

For robustness studies (paper, section 6): the DART robot gets perturbed link
masses or centres of mass while every controller keeps the nominal
:class:`~hoapstack.model.Hoap2Model`. Each perturbation of link L is

.. math::

    m_L' = s\\, m_L, \\qquad I_L' = s\\, I_L, \\qquad c_L' = c_L + \\Delta c

(mass scale s, CoM shift Delta c in the link frame [m]; inertia about the
CoM scaled with the mass, as for a denser body of the same shape).

The paper's two cases as named presets:

- ``right_hand_mass_x2``: "right-hand tip mass x2". The URDF folds the hand
  into ``r_forearm`` (the last link of the right arm, whose CoM already lies
  0.058 m past the elbow, towards the hand), so the tip mass is that link:
  its mass (0.21 -> 0.42 kg) and inertia are doubled, its CoM unchanged.
- ``body_com_x_plus_1cm``: "body mass position +0.01 m in x": the torso's
  CoM shifted by +0.01 m along the torso's x.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hoapstack.hal.exceptions import HalError


class PerturbationError(HalError):
    """A perturbation names an unknown link or preset, or has an invalid value."""


@dataclass(frozen=True, slots=True)
class LinkPerturbation:
    """One link's error.

    Attributes:
        link: the link (DART body / URDF link) name.
        mass_scale: factor on mass and inertia (> 0).
        com_shift: CoM offset in the link frame [m], (3,).
    """

    link: str
    mass_scale: float = 1.0
    com_shift: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self):
        if not (np.isfinite(self.mass_scale) and self.mass_scale > 0):
            raise PerturbationError(f"mass_scale of {self.link!r} must be > 0, "
                                    f"got {self.mass_scale}")
        shift = np.asarray(self.com_shift, dtype=float)
        if shift.shape != (3,) or not np.all(np.isfinite(shift)):
            raise PerturbationError(f"com_shift of {self.link!r} must be 3 finite numbers, "
                                    f"got {self.com_shift}")


PRESETS: dict[str, tuple[LinkPerturbation, ...]] = {
    "nominal": (),
    "right_hand_mass_x2": (LinkPerturbation("r_forearm", mass_scale=2.0),),
    "body_com_x_plus_1cm": (LinkPerturbation("torso", com_shift=(0.01, 0.0, 0.0)),),
}


def preset(name: str) -> tuple[LinkPerturbation, ...]:
    """A named perturbation set (see the module docstring)."""
    try:
        return PRESETS[name]
    except KeyError:
        raise PerturbationError(f"unknown model-error preset {name!r}; "
                                f"valid: {', '.join(PRESETS)}") from None


def resolve(perturbations) -> tuple[LinkPerturbation, ...]:
    """Accept None, a preset name, one LinkPerturbation or a sequence of them."""
    if perturbations is None:
        return ()
    if isinstance(perturbations, str):
        return preset(perturbations)
    if isinstance(perturbations, LinkPerturbation):
        return (perturbations,)
    return tuple(perturbations)


def apply_to_skeleton(skeleton, perturbations) -> None:
    """Perturb the DART skeleton's links in place."""
    for p in resolve(perturbations):
        body = skeleton.getBodyNode(p.link)
        if body is None:
            names = [skeleton.getBodyNode(i).getName() for i in range(skeleton.getNumBodyNodes())]
            raise PerturbationError(f"no link {p.link!r} to perturb; valid: {', '.join(names)}")
        inertia = body.getInertia()
        inertia.setMass(inertia.getMass() * p.mass_scale)
        inertia.setMoment(np.asarray(inertia.getMoment()) * p.mass_scale)
        inertia.setLocalCOM(np.asarray(inertia.getLocalCOM()) + np.asarray(p.com_shift))
        body.setInertia(inertia)
