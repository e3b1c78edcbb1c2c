"""The simulated HOAP-2 joint servo: explicit PD on each physics step, plus armature.

The HOAP-2 is position-controlled at 1 kHz. Its servos are modelled as a
stiff PD law evaluated on every physics step (five of 0.2 ms per 1 ms command
tick by default; two of 0.5 ms with ``physics_dt=0.0005``), with the torque
clipped at the actuator limit:

.. math::

    \\tau_i = \\mathrm{clip}\\big(k_p (q^{cmd}_i - q_i) + k_d (\\dot q^{ff}_i - \\dot q_i),
              -\\tau^{max}, \\tau^{max}\\big)

Why explicit PD and not DART's alternatives: DART's implicit joint spring
cannot be torque-limited, large implicit damping gives wrong statics, and
SERVO actuators add one constraint row per joint to the contact LCP (which
already dominates the step cost); :mod:`.implicit_servo` measures the implicit
spring (wrong statics, chatter). Explicit PD is stable when
``k_d < 2 I / dt`` and ``k_p < 4 I / dt^2`` for the smallest effective
inertia I about a joint, so each joint gets a reflected rotor inertia
(armature) ``I_a``: with I_a = 2e-3 kg m^2 the bounds are k_d < 8 N m s/rad
and k_p < 3.2e4 N m/rad at dt = 0.5 ms (20 and 2e5 at 0.2 ms; at 1 ms k_d < 4,
below the default 5: it chatters, and the safety monitor trips on it).

DART has no armature API, so the armature is added to the inertia of the
joint's child link as a thin disc spinning about the joint axis (moment I_a
about the axis, I_a/2 about the two perpendicular axes: a physical tensor,
mass and CoM unchanged, so statics are untouched).

Default sim gains (documented choices, not the robot's data sheet):
k_p = 400 N m/rad, k_d = 5 N m s/rad, tau_max = 4 N m (the URDF's effort
limit), I_a = 2e-3 kg m^2 (a small DC rotor ~1e-7 kg m^2 behind a ~1:150
gear). Per joint alone that is omega_n = sqrt(k_p / I_a) = 447 rad/s
(omega_n dt = 0.09), k_d dt / (2 I_a) = 0.25 of the damping bound (0.63 at
0.5 ms), and the
whole-body sway on the ankles (the slowest mode, ~10 Hz) decays in ~0.5 s. The
crouched stance loads the waist with 1.2 N m and each knee with 0.7 N m, so
the static sag is at most 0.003 rad: below the HAL's 0.005 rad per-tick step
cap, so holding the posture never clamps, and the CoM sinks by ~0.1 mm. The
calibration file's [servo] gains (40 N m/rad) are the real robot's
controller setting and would sag ten times more in simulation; pass them
with :meth:`ServoModel.from_calibration` to study that.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np


@dataclass(frozen=True, slots=True)
class ServoModel:
    """Per-joint servo gains and limits (scalars apply to every joint).

    Attributes:
        kp: stiffness [N m/rad].
        kd: damping [N m s/rad].
        torque_limit: actuator torque limit [N m].
        armature: reflected rotor inertia added about each joint axis [kg m^2].
    """

    kp: float | tuple[float, ...] = 400.0
    kd: float | tuple[float, ...] = 5.0
    torque_limit: float = 4.0
    armature: float = 2e-3

    def __post_init__(self):
        for name in ("kp", "kd"):
            value = np.asarray(getattr(self, name), dtype=float)
            if not np.all(np.isfinite(value)) or np.any(value < 0):
                raise ValueError(f"servo {name} must be finite and >= 0, got {value}")
        if not (self.torque_limit > 0 and np.isfinite(self.torque_limit)):
            raise ValueError(f"servo torque_limit must be > 0, got {self.torque_limit}")
        if not (self.armature >= 0 and np.isfinite(self.armature)):
            raise ValueError(f"servo armature must be >= 0, got {self.armature}")

    @classmethod
    def from_calibration(cls, calibration, **overrides) -> ServoModel:
        """The calibration file's per-joint [servo] gains (model order)."""
        return cls(kp=tuple(calibration.kp), kd=tuple(calibration.kd), **overrides)

    def stability_margin(self, dt: float) -> float:
        """Largest k_d dt / (2 I_a) over joints: below 1 is stable by the bound in the docstring."""
        if self.armature == 0:
            return float("inf")
        return float(np.max(np.asarray(self.kd)) * dt / (2.0 * self.armature))


def scaled_gains(servo: ServoModel, plant) -> ServoModel:
    """The servos of a plant whose gains differ from the model's: k_p, k_d times
    ``plant.servo_gain_scale`` (:class:`~hoapstack.hal.plant_errors.PlantErrors`)."""
    s = plant.servo_gain_scale
    if s == 1.0:
        return servo
    kp, kd = np.asarray(servo.kp, dtype=float) * s, np.asarray(servo.kd, dtype=float) * s
    return replace(servo, kp=float(kp) if kp.ndim == 0 else tuple(kp),
                   kd=float(kd) if kd.ndim == 0 else tuple(kd))


def add_armature(skeleton, joint_names, armature: float) -> None:
    """Add a rotor disc of moment ``armature`` about each joint axis to its child link [kg m^2]."""
    if armature <= 0:
        return
    for name in joint_names:
        joint = skeleton.getJoint(name)
        body = joint.getChildBodyNode()
        axis = np.asarray(joint.getAxis(), dtype=float)  # in the child body frame
        axis = axis / np.linalg.norm(axis)
        aat = np.outer(axis, axis)
        inertia = body.getInertia()
        inertia.setMoment(np.asarray(inertia.getMoment()) + armature * aat
                          + 0.5 * armature * (np.eye(3) - aat))
        body.setInertia(inertia)
