"""Joint friction of a simulated robot that is not the model (``PlantErrors`` friction).

Each joint feels, on every physics step, beside its servo's torque (which stays clipped at
the actuator limit; the friction is the gear's, not the motor's):

.. math::

    \\tau_f = -\\big(b\\, \\dot q + f_c \\tanh(\\dot q / w)\\big), \\qquad w = 0.01 \\text{ rad/s}

Above a few w this is Coulomb friction f_c sign(q') plus viscous b q'; below w the Coulomb
part fades linearly, so it cannot hold a joint still against a load as true stiction would.
Why not DART's own joint Coulomb friction (an exact constraint, stiction included): it adds
one row per joint to the contact LCP and made a standing tick about 80 % slower here
(2.1 ms -> 3.9 ms of wall time), and the emulator runs the plant for minutes; under the
stiff position servos the difference is a dead band of f_c / k_p (0.05 mrad for
reality_gap's f_c = 0.02 N m).

Stability: the term is explicit, and near rest it acts as a damper of slope b + f_c / w.
With the servo's own k_d (explicit servo law; the implicit one damps implicitly) it must
stay below the explicit bound 2 I_a / dt (:mod:`.servo`): :func:`check_stable`.
"""

from __future__ import annotations

import numpy as np

from hoapstack.hal.dart.servo import ServoModel
from hoapstack.hal.exceptions import HalError
from hoapstack.hal.plant_errors import PlantErrors

SMOOTHING_SPEED = 0.01
"""w [rad/s]: below this the Coulomb friction fades to zero (module docstring)."""


class JointFriction:
    """tau_f of the module docstring in DART's DOF layout (zero on the six root DOFs).

    Args:
        coulomb: f_c [N m]; viscous: b [N m s/rad] (every joint).
        dof_index: DART DOF index of each model joint, (21,).
        n_dofs: number of DART DOFs of the skeleton.
    """

    def __init__(self, coulomb: float, viscous: float, dof_index: np.ndarray, n_dofs: int):
        self.coulomb, self.viscous = np.zeros(n_dofs), np.zeros(n_dofs)
        self.coulomb[np.asarray(dof_index)] = coulomb
        self.viscous[np.asarray(dof_index)] = viscous

    def torques(self, dq: np.ndarray) -> np.ndarray:
        """tau_f (n_dofs,) [N m] at DART's joint rates ``dq`` (n_dofs,) [rad/s]."""
        return -(self.viscous * dq + self.coulomb * np.tanh(dq / SMOOTHING_SPEED))


def joint_friction(plant: PlantErrors, dof_index: np.ndarray, n_dofs: int
                   ) -> JointFriction | None:
    """The plant's joint friction, or None when it has none."""
    if not plant.has_friction:
        return None
    return JointFriction(plant.joint_coulomb_friction, plant.joint_viscous_friction,
                         dof_index, n_dofs)


def check_stable(plant: PlantErrors, servo: ServoModel, dt: float, implicit: bool) -> None:
    """Refuse friction whose damping slope would make the explicit step unstable:
    (k_d, if explicit) + b + f_c / w < 2 I_a / dt."""
    if not plant.has_friction:
        return
    slope = plant.joint_viscous_friction + plant.joint_coulomb_friction / SMOOTHING_SPEED
    explicit = slope + (0.0 if implicit else float(np.max(np.asarray(servo.kd))))
    bound = 2.0 * servo.armature / dt
    if explicit >= bound:
        raise HalError(f"joint friction too stiff for the {dt * 1e3:g} ms physics step: "
                       f"damping slope {explicit:.3g} N m s/rad (k_d + b + f_c / "
                       f"{SMOOTHING_SPEED} rad/s) must stay below 2 I_a / dt = {bound:.3g}")
