"""The joint servo as DART's implicit joint spring and damper: one 1 ms physics step per tick.

The explicit PD of :mod:`.servo` is stable only for ``k_d < 2 I_a / dt``
(20 N m s/rad at 0.2 ms, 4 at 1 ms: the default k_d = 5 would chatter at
1 ms). DART integrates a joint's own spring k and damper d implicitly: its
articulated-body pass uses the joint inertia plus ``dt d + dt^2 k``, i.e. the
torque it applies over the step is

.. math::

    \\tau = -k (q + \\Delta t\\, \\dot q^{+} - q_0) - d\\, \\dot q^{+}

with the end-of-step rate q'^+, which is stable for any k, d, dt. The servo
law is that with k = k_p, d = k_d and the rest position q_0 = 0, plus the
explicit generalised force ``k_p q_cmd + k_d q'_ff`` (the constant part of
the PD, one ``setForces`` call per step instead of 21 rest-position calls):

.. math::

    \\tau = k_p (q^{cmd} - q - \\Delta t\\, \\dot q^{+}) + k_d (\\dot q^{ff} - \\dot q^{+})

The torque limit: an implicit spring has none. Before each step the
torque the spring will apply is estimated with the start rate,
``k_p (q_cmd - q - dt q') + k_d (q'_ff - q')``; a joint whose estimate is past
``tau_max`` leaves the spring for that step (k = d = 0 on its DOF) and gets the
clipped estimate as an explicit force, and is counted in ``saturated`` as the
explicit law counts its steps at the limit. In the reference punch that
happens on 39 joint-steps in 3 s (of 315,000), in the 1 N s push never, so the
switch is rare and the DOF calls it costs are made only when a joint's mode
changes.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hoapstack.hal.dart.servo import ServoModel
from hoapstack.hal.dart.servo_law import ServoLaw


class ImplicitServoLaw(ServoLaw):
    """The PD servo as DART joint springs and dampers (module docstring).

    Args:
        servo: gains and limits.
        dof_index: DART DOF index of each model joint, (21,).
        robot: the DART skeleton whose joint DOFs carry the springs.
        dt: the physics step [s] (the spring's ``dt q'`` term in the limit's estimate).
    """

    def __init__(self, servo: ServoModel, dof_index: np.ndarray, robot: Any, dt: float):
        self._dofs = [robot.getDof(int(i)) for i in dof_index]
        self._implicit = np.ones(len(dof_index), dtype=bool)  # joint on its spring now
        self._dt = dt
        super().__init__(servo, dof_index, robot.getNumDofs())
        for dof in self._dofs:
            dof.setRestPosition(0.0)

    def set_gains(self, kp: np.ndarray | None = None, kd: np.ndarray | None = None) -> None:
        """Replace the per-joint gains (model order), on the springs of the joints on them."""
        super().set_gains(kp, kd)
        for j in np.flatnonzero(self._implicit):
            self._spring(int(j), True)

    def _spring(self, j: int, on: bool) -> None:
        """Put joint j (model order) on its implicit spring and damper, or take it off."""
        dof, i = self._dofs[j], int(self.index[j])
        dof.setSpringStiffness(float(self._kp[i]) if on else 0.0)
        dof.setDampingCoefficient(float(self._kd[i]) if on else 0.0)

    def torques(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """The explicit part of the servo's generalised forces (n_dofs,) for this step.

        Joints within the torque limit get ``k_p q_cmd + k_d q'_ff`` (their spring adds the
        rest); joints past it the clipped torque estimate, off their spring.
        """
        estimate = self._kp * (self._q - q - self._dt * dq) + self._kd * (self._dq - dq)
        over = np.abs(estimate) > self.limit
        forces = self._kp * self._q + self._kd * self._dq
        saturated = over[self.index]
        if saturated.any():
            self.saturated += saturated
            forces[over] = np.clip(estimate[over], -self.limit, self.limit)
        changed = np.flatnonzero(saturated == self._implicit)  # implicit now saturated, or back
        for j in changed:
            self._implicit[j] = not saturated[j]
            self._spring(int(j), bool(self._implicit[j]))
        return forces
