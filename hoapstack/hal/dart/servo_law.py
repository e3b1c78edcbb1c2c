"""The explicit servo PD law, evaluated on every physics step (the equation of :mod:`.servo`).

:class:`ServoLaw` holds the gains and targets in DART's DOF layout and computes

.. math::

    \\tau = \\mathrm{clip}\\big(K_p (q_t - q) + K_d (\\dot q_t - \\dot q),
           -\\tau^{max}, \\tau^{max}\\big)

with the compiled :func:`pd_torques` (one call per step; it counts the steps each joint
spends at the limit). Apart from :mod:`.servo` (the gains, the armature) so that the
configuration, which every command line parses, does not load the compiler.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from hoapstack.hal.dart.servo import ServoModel


@njit(cache=True)
def pd_torques(kp: np.ndarray, kd: np.ndarray, q_t: np.ndarray, dq_t: np.ndarray,
               q: np.ndarray, dq: np.ndarray, limit: float, joints: np.ndarray,
               saturated: np.ndarray) -> np.ndarray:
    """tau = clip(K_p (q_t - q) + K_d (q'_t - q'), -tau_max, tau_max) over DART's DOFs (the
    module docstring), counting saturated[j] += 1 for each model joint j (DOF joints[j])
    at the limit (compiled: one call per physics step)."""
    tau = kp * (q_t - q) + kd * (dq_t - dq)
    for j in range(len(joints)):
        i = joints[j]
        if abs(tau[i]) > limit:
            saturated[j] += 1
            tau[i] = limit if tau[i] > 0.0 else -limit
    return tau


class ServoLaw:
    """The PD law in DART's DOF layout, allocation-light for the 5 kHz inner loop.

    Gains and targets are kept as full-length DOF vectors (zero on the six root
    DOFs), so each physics step is a few vector operations on DART's own arrays
    with no fancy indexing.

    Args:
        servo: gains and limits.
        dof_index: DART DOF index of each model joint, (21,).
        n_dofs: number of DART DOFs of the skeleton.
    """

    def __init__(self, servo: ServoModel, dof_index: np.ndarray, n_dofs: int):
        n = len(dof_index)
        self.index = np.asarray(dof_index)
        # DART numbers the 21 joints after the 6 root DOFs in model order: a slice then
        # (a view, no gather) for the per-tick target update
        run = np.arange(self.index[0], self.index[0] + n) if n else self.index
        self._slot = (slice(int(self.index[0]), int(self.index[0]) + n)
                      if n and np.array_equal(self.index, run) else self.index)
        self._dq_zero = True  # _dq holds zeros (no feed-forward), skip rewriting them
        self.limit = float(servo.torque_limit)
        self._kp, self._kd = np.zeros(n_dofs), np.zeros(n_dofs)
        self._q, self._dq = np.zeros(n_dofs), np.zeros(n_dofs)
        self.set_gains(np.broadcast_to(np.asarray(servo.kp, dtype=float), (n,)),
                       np.broadcast_to(np.asarray(servo.kd, dtype=float), (n,)))
        self.saturated = np.zeros(n, dtype=np.int64)  # physics steps at the torque limit, per joint
        self.torques(self._q, self._dq)  # compile (or load) the kernel before the first step
        self.saturated[:] = 0

    @property
    def kp(self) -> np.ndarray:
        """Stiffness per joint, model order [N m/rad] (a copy)."""
        return self._kp[self.index]

    @property
    def kd(self) -> np.ndarray:
        """Damping per joint, model order [N m s/rad] (a copy)."""
        return self._kd[self.index]

    def set_gains(self, kp: np.ndarray | None = None, kd: np.ndarray | None = None) -> None:
        """Replace the per-joint gains (model order)."""
        if kp is not None:
            self._kp[self.index] = kp
        if kd is not None:
            self._kd[self.index] = kd

    def set_target(self, q_cmd: np.ndarray, dq_ff: np.ndarray | None) -> None:
        """The servo targets [rad], [rad/s] (model order) until the next call."""
        self._q[self._slot] = q_cmd
        if dq_ff is not None:
            self._dq[self._slot] = dq_ff
            self._dq_zero = False
        elif not self._dq_zero:
            self._dq[self._slot] = 0.0
            self._dq_zero = True

    def torques(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Generalised forces (n_dofs,) for DART's full q, dq (:func:`pd_torques`); root DOFs
        get zero (their gains are zero)."""
        return pd_torques(self._kp, self._kd, self._q, self._dq, q, dq, self.limit, self.index,
                          self.saturated)
