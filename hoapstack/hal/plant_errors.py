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
- latency: a command takes effect ``latency_ticks`` ticks (1 ms each) after it is written;
- joint friction: each joint feels ``tau_f = -(b q' + f_c tanh(q' / w))``, Coulomb
  ``joint_coulomb_friction`` f_c [N m] smoothed over w = 0.01 rad/s
  (:mod:`hoapstack.hal.dart.friction`) and viscous ``joint_viscous_friction`` b
  [N m s/rad]: gears and bearings the servo's PD must push through;
- sensor noise: every tick each reading gets zero-mean Gaussian noise of its own standard
  deviation, ``encoder_noise`` [rad] on q, ``gyro_noise`` [rad/s], ``accel_noise``
  [m/s^2] and ``sole_force_noise`` [N] on each of the eight sole sensors, drawn from a
  generator seeded by ``noise_seed`` (:mod:`hoapstack.hal.sensor_noise`): the same seed
  gives the same noise, tick by tick; another seed, another run. The servos close their
  loops on the true angle (the noise is on what the host reads); the joint rates dq of a
  DART frame stay the simulator's (the serial robot sends no rates: its host differences
  the noisy counts).

Engine-independent: a backend applies them with :meth:`PlantErrors.measured` on its
frames, :class:`~hoapstack.hal.sensor_noise.SensorNoise` on each tick's readings and
:meth:`PlantErrors.actuated` on its targets; the links, the servo gains and the friction are
the engine's (:mod:`hoapstack.hal.dart.plant_errors`, :mod:`hoapstack.hal.dart.friction`).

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
  gains -10 %, the sole sensor and encoder patterns, 1 ms more latency, and (only here)
  joint friction and sensor noise of :data:`GAP_FRICTION` and :data:`GAP_NOISE`:

  - friction f_c = 0.02 N m (0.5 % of the servos' 4 N m limit: a small servo's gear train;
    under k_p = 400 N m/rad it holds a joint at most f_c / k_p = 0.05 mrad, 0.6 counts, off
    its target) and b = 0.01 N m s/rad (0.05 N m at the 5 rad/s joint speed limit);
  - encoders 0.1 count (8 urad): an encoder at rest flickers between two counts only when
    it sits within a fraction of a count of an edge, so 0.1 count makes a few joints
    flicker, not all (0.5 count made every joint flicker; the serial host's joint rates are
    differences of the counts, and the CoM-bias watch, which needs |c'| < 2 mm/s, then saw
    36 quiet ticks in a run instead of 660 and gave no estimate; 0.1 count: 436, the same
    estimate within 0.4 mm);
  - gyro 0.004 rad/s (0.23 deg/s): a MEMS rate gyro of 0.01 deg/s/sqrt(Hz) over the 500 Hz
    band of a 1 kHz sample;
  - accelerometer 0.03 m/s^2 (3 mg): 150 ug/sqrt(Hz) over the same band;
  - sole sensors 0.2 N each (0.3 % of the robot's 70 N weight): the strain-gauge amplifiers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from hoapstack.hal.exceptions import HalError
from hoapstack.model_errors import LinkPerturbation, resolve

N_JOINTS, N_SOLE = 21, 8
FRICTION_FIELDS = ("joint_coulomb_friction", "joint_viscous_friction")
NOISE_FIELDS = ("encoder_noise", "gyro_noise", "accel_noise", "sole_force_noise")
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
        joint_coulomb_friction: f_c of every joint [N m] (>= 0).
        joint_viscous_friction: b of every joint [N m s/rad] (>= 0).
        encoder_noise, gyro_noise, accel_noise, sole_force_noise: standard deviations of
            the readings' noise [rad], [rad/s], [m/s^2], [N] (>= 0).
        noise_seed: seed of the noise (an integer >= 0).
    """

    links: tuple[LinkPerturbation, ...] = ()
    servo_gain_scale: float = 1.0
    sole_force_gain: tuple[float, ...] = field(default=(1.0,) * N_SOLE)
    sole_force_bias: tuple[float, ...] = field(default=(0.0,) * N_SOLE)
    encoder_offset: tuple[float, ...] = field(default=(0.0,) * N_JOINTS)
    latency_ticks: int = 0
    joint_coulomb_friction: float = 0.0
    joint_viscous_friction: float = 0.0
    encoder_noise: float = 0.0
    gyro_noise: float = 0.0
    accel_noise: float = 0.0
    sole_force_noise: float = 0.0
    noise_seed: int = 0

    def __post_init__(self):
        object.__setattr__(self, "links", resolve(self.links))
        if not (math.isfinite(self.servo_gain_scale) and self.servo_gain_scale > 0):
            raise PlantErrorSpecError(f"servo_gain_scale must be > 0, got "
                                      f"{self.servo_gain_scale}")
        for name, n in (("sole_force_gain", N_SOLE), ("sole_force_bias", N_SOLE),
                        ("encoder_offset", N_JOINTS)):
            object.__setattr__(self, name, _vector(getattr(self, name), n, name))
        for name in ("latency_ticks", "noise_seed"):
            value = getattr(self, name)
            if int(value) != value or value < 0:
                raise PlantErrorSpecError(f"{name} must be an integer >= 0, got {value}")
        for name in (*FRICTION_FIELDS, *NOISE_FIELDS):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise PlantErrorSpecError(f"{name} must be a finite number >= 0, got {value}")

    @cached_property  # asked every tick by a backend: worked out once
    def encoders_off(self) -> bool:
        """True if any encoder has an offset (servo targets and readings are shifted)."""
        return any(self.encoder_offset)

    @cached_property
    def has_friction(self) -> bool:
        """True if the joints feel friction."""
        return any(getattr(self, name) for name in FRICTION_FIELDS)

    @cached_property
    def noisy(self) -> bool:
        """True if any reading gets noise."""
        return any(getattr(self, name) for name in NOISE_FIELDS)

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
GAP_FRICTION = (0.02, 0.01)
"""reality_gap's joint friction: f_c [N m], b [N m s/rad] (module docstring)."""
GAP_NOISE = (0.1 * RAD_PER_COUNT, 0.004, 0.03, 0.2)
"""reality_gap's sensor noise, standard deviations of the encoders [rad], gyro [rad/s],
accelerometer [m/s^2] and sole sensors [N] (module docstring)."""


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
            servo_gain_scale=0.9, encoder_offset=ENCODER_OFFSETS, latency_ticks=1,
            joint_coulomb_friction=GAP_FRICTION[0], joint_viscous_friction=GAP_FRICTION[1],
            encoder_noise=GAP_NOISE[0], gyro_noise=GAP_NOISE[1], accel_noise=GAP_NOISE[2],
            sole_force_noise=GAP_NOISE[3]),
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
