"""Errors of a robot description: link masses and centres of mass that differ from the URDF.

The paper (section 6) tests robustness by making the *controller's model* wrong while the
robot stays as it is; the sim-to-real question is the other way round, a *plant* (the
simulated robot) that differs from the model. Both use the perturbations defined here:

- ``--model-error``: :class:`~hoapstack.model.Hoap2Model` built with ``error=...``, the
  model the whole-body controller computes with (pinocchio);
- ``--plant-error``: the DART robot (:mod:`hoapstack.hal.dart.plant_errors`).

Each perturbation of link L is

.. math::

    m_L' = s\\, m_L, \\qquad I_L' = s\\, I_L, \\qquad c_L' = c_L + \\Delta c

(mass scale s, CoM shift Delta c in the link frame [m]; inertia about the CoM scaled with
the mass, as for a denser body of the same shape).

The paper's two cases as named presets:

- ``tip_mass_x2``: "mass of the right arm's tip is over-estimated as double the true
  parameter". The URDF folds the hand into ``r_forearm`` (the last link of the right arm,
  whose CoM lies 0.058 m past the elbow, towards the hand), so the tip mass is that link:
  its mass (0.21 -> 0.42 kg) and inertia doubled, its CoM unchanged.
- ``body_com_x_plus_1cm``: "position of body mass is 0.01 m biased in the x-axis
  direction": the torso's CoM shifted by +0.01 m along the torso's x. The torso holds
  2.46 of the 7.16 kg, so this moves the whole-body CoM by 3.4 mm.
- ``wholebody_com_x_plus_1cm``: the other reading of the same sentence, the whole-body CoM
  biased by +0.01 m in world x in the crouched stance. Carried by the torso: its CoM moves
  by Delta c = (M / m_torso) R^T (0.01, 0, 0) = (29.09, 0, 1.02) mm in the torso frame
  (M = 7.16 kg, m_torso = 2.46 kg, R the stance's torso pitch of 0.035 rad), which shifts
  the model's whole-body CoM by (10.00, 0, 0.0005) mm in the world.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hoapstack.exceptions import ModelError


class PerturbationError(ModelError):
    """A perturbation names an unknown link or preset, or has an invalid value."""


@dataclass(frozen=True, slots=True)
class LinkPerturbation:
    """One link's error.

    Attributes:
        link: the link (URDF link / DART body) name.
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
    "tip_mass_x2": (LinkPerturbation("r_forearm", mass_scale=2.0),),
    "body_com_x_plus_1cm": (LinkPerturbation("torso", com_shift=(0.01, 0.0, 0.0)),),
    "wholebody_com_x_plus_1cm": (LinkPerturbation("torso", com_shift=(0.02909, 0.0, 0.00102)),),
}
"""The named perturbation sets (module docstring)."""


def preset(name: str) -> tuple[LinkPerturbation, ...]:
    """A named perturbation set (see the module docstring)."""
    try:
        return PRESETS[name]
    except KeyError:
        raise PerturbationError(f"unknown error preset {name!r}; "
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


def describe(perturbations) -> str:
    """A preset's name, "nominal" for none, else the perturbations' repr (for summaries)."""
    if perturbations is None or perturbations == ():
        return "nominal"
    return perturbations if isinstance(perturbations, str) else repr(perturbations)


def perturbed_urdf(urdf: Path, perturbations) -> str:
    """The URDF text of ``urdf`` with each perturbed link's ``<inertial>`` rewritten:
    ``mass`` and every ``inertia`` entry times s, ``origin xyz`` plus the CoM shift
    (both in the link frame, as URDF expresses them)."""
    tree = ET.parse(urdf)
    links = {link.get("name"): link for link in tree.getroot().iter("link")}
    for p in resolve(perturbations):
        link = links.get(p.link)
        inertial = link.find("inertial") if link is not None else None
        if inertial is None:
            raise PerturbationError(f"no link {p.link!r} with mass to perturb in {urdf}; "
                                    f"valid: {', '.join(sorted(n for n in links if n))}")
        mass, inertia = inertial.find("mass"), inertial.find("inertia")
        origin = inertial.find("origin")
        if mass is None or inertia is None:
            raise PerturbationError(f"link {p.link!r} has no mass/inertia in {urdf}")
        mass.set("value", repr(float(mass.get("value", "0")) * p.mass_scale))
        for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
            inertia.set(key, repr(float(inertia.get(key, "0")) * p.mass_scale))
        if origin is None:
            origin = ET.SubElement(inertial, "origin")
        xyz = np.array([float(v) for v in origin.get("xyz", "0 0 0").split()])
        origin.set("xyz", " ".join(repr(float(v)) for v in xyz + np.asarray(p.com_shift)))
    return ET.tostring(tree.getroot(), encoding="unicode")
