"""Plant errors: how a real HOAP-2 differs from its model, for the simulated robot.

``--plant-error PRESET`` makes the simulated robot (DART, also behind the emulator) differ
from the URDF that the controller computes with; nothing here touches the controller's
model (that is ``--model-error``, :mod:`hoapstack.model_errors`). A :class:`PlantErrors`
holds every kind of difference a real robot shows:

- link masses and centres of mass (:class:`~hoapstack.model_errors.LinkPerturbation`);
- servo gains: the joint PD's k_p and k_d times ``servo_gain_scale``;
- sole force sensors: each of the eight reads ``f_meas = g_k f + b_k`` (gain, bias [N]);
- encoders: each joint reads ``q_meas = q + o_j`` and its servo, closing the loop on the
  same encoder, holds the true angle ``q_cmd - o_j`` (offset [rad]);
- latency: a command takes effect ``latency_ticks`` ticks (1 ms each) after it is written.

Engine-independent: a backend applies them with :meth:`PlantErrors.measured` on its
frames and :meth:`PlantErrors.actuated` on its targets; the links and the servo gains are
the engine's (:mod:`hoapstack.hal.dart.plant_errors`).

The presets (:data:`PLANT_PRESETS`), each with why its size is plausible for a HOAP-2:

- ``tip_mass_x2``, ``body_com_x_plus_1cm``: the paper's two cases, in the robot;
- ``body_com_{x,y}_{plus,minus}_1cm``: the torso (2.46 kg of 7.16) carries the boards,
  the battery mount and the cable loom; 1 cm moves the whole-body CoM 3.4 mm;
- ``masses_{plus,minus}_10pct``: every link's mass and inertia +-10 %: the spec sheet's
  7 kg against cables, covers and screws the CAD model leaves out;
- ``servo_gains_minus_20pct``: k_p, k_d -20 %: supply voltage sag and warm motors;
- ``sole_force_errors``: gains 0.9-1.1 and biases of -1.5 ... +1.5 N in a fixed pattern:
  the strain-gauge sole sensors drift with temperature and load history;
- ``encoder_offsets``: +-3 counts in a fixed pattern (209 counts/deg, 0.25 mrad): the
  zero-position calibration against the joint marks;
- ``latency_2ms``: 2 ms more between a command and its effect: a USB-serial adapter's
  latency timer and a busy RT link;
- ``reality_gap``: several at once, each smaller: torso CoM +5 mm in x, masses +5 %, servo
  gains -10 %, the sole sensor and encoder patterns, 1 ms more latency.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from hoapstack.hal.exceptions import HalError
from hoapstack.model_errors import LinkPerturbation, resolve

N_JOINTS, N_SOLE = 21, 8
RAD_PER_COUNT = math.radians(1.0) / 209.0
"""One encoder count [rad] (robots/hoap2/calibration.toml: 209 counts per degree)."""


class PlantErrorSpecError(HalError):
    """A plant error preset that does not exist, or values out of range."""


def _vector(value, n: int, name: str) -> tuple[float, ...]:
    v = np.broadcast_to(np.asarray(value, dtype=float), (n,)) if np.ndim(value) == 0 \
        else np.asarray(value, dtype=float)
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise PlantErrorSpecError(f"{name} must be a finite number or {n} of them, got {value}")
    return tuple(float(x) for x in v)


@dataclass(frozen=True)
class PlantErrors:
    """Every way the simulated robot differs from the model (module docstring).

    Attributes:
        links: link mass / CoM errors.
        servo_gain_scale: factor on the servos' k_p and k_d (> 0).
        sole_force_gain, sole_force_bias: per sole sensor (8,) in SOLE_FORCE_ORDER [-], [N].
        encoder_offset: per joint (21,) in model order [rad].
        latency_ticks: ticks (1 ms) between writing a command and its effect (>= 0).
    """

    links: tuple[LinkPerturbation, ...] = ()
    servo_gain_scale: float = 1.0
    sole_force_gain: tuple[float, ...] = field(default=(1.0,) * N_SOLE)
    sole_force_bias: tuple[float, ...] = field(default=(0.0,) * N_SOLE)
    encoder_offset: tuple[float, ...] = field(default=(0.0,) * N_JOINTS)
    latency_ticks: int = 0

    def __post_init__(self):
        object.__setattr__(self, "links", resolve(self.links))
        if not (math.isfinite(self.servo_gain_scale) and self.servo_gain_scale > 0):
            raise PlantErrorSpecError(f"servo_gain_scale must be > 0, got "
                                      f"{self.servo_gain_scale}")
        for name, n in (("sole_force_gain", N_SOLE), ("sole_force_bias", N_SOLE),
                        ("encoder_offset", N_JOINTS)):
            object.__setattr__(self, name, _vector(getattr(self, name), n, name))
        if int(self.latency_ticks) != self.latency_ticks or self.latency_ticks < 0:
            raise PlantErrorSpecError(f"latency_ticks must be an integer >= 0, got "
                                      f"{self.latency_ticks}")

    @cached_property  # asked every tick by a backend: worked out once
    def encoders_off(self) -> bool:
        """True if any encoder has an offset (servo targets and readings are shifted)."""
        return any(self.encoder_offset)

    @cached_property
    def senses_wrong(self) -> bool:
        """True if any reading differs from the truth (the frame must be rewritten)."""
        return (self.sole_force_gain != (1.0,) * N_SOLE or any(self.sole_force_bias)
                or self.encoders_off)

    def measured(self, q: np.ndarray, sole_forces: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
        """What the sensors read: q_meas = q + o, f_meas = g f + b (read-only arrays)."""
        q_meas = np.asarray(q) + np.asarray(self.encoder_offset)
        f_meas = np.asarray(self.sole_force_gain) * sole_forces + np.asarray(self.sole_force_bias)
        for a in (q_meas, f_meas):
            a.setflags(write=False)
        return q_meas, f_meas

    def actuated(self, q_cmd: np.ndarray) -> np.ndarray:
        """The true angle a servo holds for the command: q_cmd - o (its encoder is off)."""
        return np.asarray(q_cmd, dtype=float) - np.asarray(self.encoder_offset)


def _pattern(values: tuple[float, ...], n: int) -> tuple[float, ...]:
    """A fixed, repeatable pattern of n values cycling through ``values``."""
    return tuple(values[k % len(values)] for k in range(n))


def _all_links(scale: float, skip: str = "") -> tuple[LinkPerturbation, ...]:
    """Every link of the robot's URDF that has a mass, scaled by ``scale``."""
    import xml.etree.ElementTree as ET

    from hoapstack.paths import default_urdf

    root = ET.parse(default_urdf()).getroot()
    return tuple(LinkPerturbation(link.get("name", ""), mass_scale=scale)
                 for link in root.iter("link")
                 if link.find("inertial") is not None and link.get("name") != skip)


SOLE_GAINS = _pattern((1.1, 0.9, 0.95, 1.05), N_SOLE)
SOLE_BIASES = _pattern((1.5, -1.0, 0.5, -1.5), N_SOLE)
ENCODER_OFFSETS = tuple(c * RAD_PER_COUNT for c in _pattern((3, -2, 1, -3, 2), N_JOINTS))


def _torso(dx: float = 0.0, dy: float = 0.0) -> tuple[LinkPerturbation, ...]:
    return (LinkPerturbation("torso", com_shift=(dx, dy, 0.0)),)


def _presets() -> dict[str, PlantErrors]:
    sensors = PlantErrors(sole_force_gain=SOLE_GAINS, sole_force_bias=SOLE_BIASES)
    return {
        "nominal": PlantErrors(),
        "tip_mass_x2": PlantErrors(links=resolve("tip_mass_x2")),
        "body_com_x_plus_1cm": PlantErrors(links=_torso(dx=0.01)),
        "body_com_x_minus_1cm": PlantErrors(links=_torso(dx=-0.01)),
        "body_com_y_plus_1cm": PlantErrors(links=_torso(dy=0.01)),
        "body_com_y_minus_1cm": PlantErrors(links=_torso(dy=-0.01)),
        "masses_plus_10pct": PlantErrors(links=_all_links(1.1)),
        "masses_minus_10pct": PlantErrors(links=_all_links(0.9)),
        "servo_gains_minus_20pct": PlantErrors(servo_gain_scale=0.8),
        "sole_force_errors": sensors,
        "encoder_offsets": PlantErrors(encoder_offset=ENCODER_OFFSETS),
        "latency_2ms": PlantErrors(latency_ticks=2),
        "reality_gap": replace(
            sensors, links=_all_links(1.05, skip="torso")
            + (LinkPerturbation("torso", mass_scale=1.05, com_shift=(0.005, 0.0, 0.0)),),
            servo_gain_scale=0.9, encoder_offset=ENCODER_OFFSETS, latency_ticks=1),
    }


PLANT_PRESETS: dict[str, PlantErrors] = {}
"""The named plant errors (module docstring); filled on first use."""


def plant_presets() -> dict[str, PlantErrors]:
    """:data:`PLANT_PRESETS`, built once (the link list reads the URDF)."""
    if not PLANT_PRESETS:
        PLANT_PRESETS.update(_presets())
    return PLANT_PRESETS


def resolve_plant(value) -> PlantErrors:
    """A :class:`PlantErrors` from None, a preset name, link perturbations or itself."""
    if value is None or value == ():
        return PlantErrors()
    if isinstance(value, PlantErrors):
        return value
    if isinstance(value, str):
        presets = plant_presets()
        if value not in presets:
            raise PlantErrorSpecError(f"unknown plant-error preset {value!r}; valid: "
                                      f"{', '.join(presets)}")
        return presets[value]
    return PlantErrors(links=resolve(value))
