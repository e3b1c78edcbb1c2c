r"""The still robot's stance: the posture the controller settles in with the CoM held and the
right fist at a given point (quasi-static, no dynamics).

Holding the CoM over the feet while the arm reaches forward, the controller moves the rest of
the body back: the torso retreats (HOAP-2, crouched: 7 mm when the fist goes from its start
to x = 0.2 m in the torso frame). Whatever is placed in the world relative to the fist's
target in the torso frame (the punching task's ball) must be placed from this stance, not
from the start's.

The stance is the fixed point of the controller's own redundancy resolution
(:class:`~.ik.com_ik.ComIk`: feet held, CoM task, fist task in its null space, the same
weights and limits) integrated without dynamics, with proportional targets:

.. math::

    q_{k+1} = q_k + \dot q(q_k)\,dt, \qquad
    v_C = K\,(c_0 - c(q_k)), \qquad v_f = K\,(f^* - f(q_k))

where c is the CoM over the left sole (torso axes; the held feet fix the torso's
orientation, so this is the world CoM relative to the feet) and f the fist, torso frame.
Both errors decay as (1 - K dt)^k once no joint is at its velocity limit.
"""

from __future__ import annotations

import numpy as np

from hoapstack.constants import TICK
from hoapstack.exceptions import HoapError
from hoapstack.model import Hoap2Model
from hoapstack.wholebody.ik.com_ik import LEFT, ComIk, IkWeights


class StanceError(HoapError):
    """The fist target cannot be reached with the CoM held (the iteration does not settle)."""


_WEIGHTS = IkWeights()  # the controller's default joint costs


def still_stance(model: Hoap2Model, q0: np.ndarray, fist: np.ndarray,
                 weights: IkWeights = _WEIGHTS, gain: float = 20.0, dt: float = TICK,
                 tol: float = 1e-6, max_steps: int = 5000) -> np.ndarray:
    """Joint angles [rad], (21,), of the stance with the CoM (over the feet) of ``q0`` and the
    right fist at ``fist`` [m], (3,), torso frame (module docstring).

    Raises:
        StanceError: the errors are not below ``tol`` [m] after ``max_steps`` steps.
    """
    ik = ComIk(model, dt, weights)
    ik.hold_feet(q0)
    q = np.array(q0, dtype=float)
    target = np.asarray(fist, dtype=float)
    ik.prepare(q)
    c0 = ik.com_t - ik.sole_pos_t[LEFT]
    for _ in range(max_steps):
        ik.prepare(q)
        e_com = c0 - (ik.com_t - ik.sole_pos_t[LEFT])
        e_fist = target - ik.fist_t
        if max(np.abs(e_com).max(), np.abs(e_fist).max()) < tol:
            return q
        q_dot, _ = ik.solve_prepared(q, gain * e_com, gain * e_fist)
        q = q + q_dot * dt
    raise StanceError(f"the fist cannot settle at {np.round(target, 4).tolist()} m (torso "
                      f"frame) with the CoM held: still {1e3 * np.abs(e_fist).max():.2f} mm "
                      f"off after {max_steps} steps")
