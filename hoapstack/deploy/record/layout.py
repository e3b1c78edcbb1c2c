"""One control tick as a flat row of float64: what crosses from the control thread.

The control thread copies the arrays it already has (a sensor frame, the command sent,
the command applied, the controller's internals) into one row of a ring with a handful
of ``np.concatenate(..., out=...)`` calls; the recorder turns rows into the three tick
messages (:data:`~.log_messages.TICK_TYPES`) elsewhere. Layout (:data:`FIELDS`):

``t tick health has_truth zmp_margin force_total com_error controlled ref_mode | q dq q_sent
q_applied dq_ff | sole gyro accel | com_true base_pose | com com_velocity com_desired zmp
zmp_desired pid_integral pid_p pid_i pid_d fist fist_target arm_velocity ref_position
ref_velocity ref_acceleration``
"""

from __future__ import annotations

import numpy as np

from hoapstack.deploy.messages import N_JOINTS
from hoapstack.deploy.record.log_messages import field_sizes
from hoapstack.deploy.schema import Message

_J = N_JOINTS
FIELDS: tuple[tuple[str, int], ...] = (
    # scalars first, then every array back to back: one concatenate fills them all
    ("t", 1), ("tick", 1), ("health", 1), ("has_truth", 1),
    ("zmp_margin", 1), ("force_total", 1), ("com_error", 1), ("controlled", 1), ("ref_mode", 1),
    ("position", _J), ("velocity", _J), ("target_sent", _J), ("target_applied", _J),
    ("velocity_ff", _J),
    ("sole_forces", 8), ("gyro", 3), ("accel", 3),
    ("com_true", 3), ("base_pose", 7),
    ("com", 3), ("com_velocity", 3), ("com_desired", 2), ("zmp", 2), ("zmp_desired", 2),
    ("pid_integral", 2), ("pid_p", 2), ("pid_i", 2), ("pid_d", 2),
    ("fist", 3), ("fist_target", 3), ("arm_velocity", _J),
    ("ref_position", 2), ("ref_velocity", 2), ("ref_acceleration", 2),
)
N_SCALARS = 5
"""Leading scalars of a control block (:func:`wholebody_internals`); arrays follow."""
OFFSETS: dict[str, tuple[int, int]] = {}
_o = 0
for _name, _n in FIELDS:
    OFFSETS[_name] = (_o, _n)
    _o += _n
WIDTH = _o
"""Values in a row."""

_ARRAYS = slice(OFFSETS["position"][0], WIDTH)


def _zeros(n: int) -> np.ndarray:
    z = np.zeros(n)
    z.setflags(write=False)
    return z


_ZEROS_J, _ZEROS_3, _ZEROS_7 = _zeros(_J), _zeros(3), _zeros(7)
_NO_CONTROL = (0.0, 0.0, 0.0, 0, 0, _zeros(3), _zeros(3), _zeros(2), _zeros(2), _zeros(2),
               _zeros(2), _zeros(6), _zeros(3), _zeros(3), _zeros(_J), _zeros(2), _zeros(2),
               _zeros(2))
_REF_MODES = {"position": 1, "velocity": 2}


def pack(row: np.ndarray, tick: int, frame, sent, applied, control: tuple | None) -> None:
    """Fill ``row`` (WIDTH,) from one tick's objects: only copies, nothing computed.

    One ``np.concatenate`` for every array and a store per scalar: the cost on the
    control thread is mostly numpy's per-call overhead, so the calls are few.

    Args:
        row: the destination, e.g. a slot of the shared-memory ring.
        tick: the tick index (the tick channels' ``seq``).
        frame: the :class:`~hoapstack.hal.types.SensorFrame` the controller saw.
        sent, applied: the :class:`~hoapstack.hal.types.JointCommand` the controller
            returned and the one the backend applied (``write``'s result).
        control: the controller's internals (:func:`wholebody_internals`), or None (zeros).
    """
    c = control if control is not None else _NO_CONTROL
    truth = frame.truth
    ff = sent.dq_ff
    row[0] = frame.t
    row[1] = tick
    row[2] = frame.health
    row[4] = c[0]
    row[5] = c[1]
    row[6] = c[2]
    row[7] = c[3]
    row[8] = c[4]
    if truth is not None:
        row[3] = 1.0
        com_true, pose = truth.com, truth.base_pose
    else:
        row[3] = 0.0
        com_true, pose = _ZEROS_3, _ZEROS_7
    np.concatenate((frame.q, frame.dq, sent.q_target, applied.q_target,
                    ff if ff is not None else _ZEROS_J, frame.sole_forces, frame.gyro,
                    frame.accel, com_true, pose, *c[N_SCALARS:]), out=row[_ARRAYS])


def wholebody_internals(controller, controlled: int = 0, reference=None) -> tuple:
    """The CONTROL block of a :class:`~hoapstack.wholebody.controller.Controller`, by reference.

    The arrays are the controller's live (mutable) state: :func:`pack` must copy them on
    the control thread, before the next tick overwrites them.

    Args:
        controller: the controller.
        controlled: how it ran this tick (``ControlTick.controlled``: 0 unknown/none,
            1 tick, 2 first tick from the measured posture, 3 take_over); a replay
            (:mod:`.replay.controller`) uses only ticks with ``controlled > 0``.
        reference: the :class:`~hoapstack.wholebody.references.ComReference` it was given
            (None: it held its start).
    """
    s, pid = controller.state, controller.pid
    if pid is not None:
        integral, terms = pid.integral, pid.terms  # terms: P, I, D (x, y each)
    else:
        integral, terms = _NO_CONTROL[10], _NO_CONTROL[11]
    if reference is None:
        mode, ref = 0, _NO_CONTROL[-3:]
    else:
        mode = _REF_MODES[reference.mode]
        ref = (reference.position, reference.velocity, reference.acceleration)
    return (s.zmp_margin, s.force_total, s.com_error, controlled, mode, s.com, s.com_velocity,
            s.com_ref, s.zmp, s.zmp_objective, integral, terms, s.fist, s.fist_target,
            s.arm_velocity, *ref)


def indices(cls: type[Message]) -> np.ndarray:
    """Row indices of ``cls``'s body values in wire order (for ``row[indices].tolist()``)."""
    out: list[int] = []
    for name, _, count in field_sizes(cls):
        start, n = OFFSETS[name]
        if n != count:
            raise TypeError(f"{cls.NAME}.{name}: {count} values, the row has {n}")
        out += range(start, start + n)
    return np.array(out, dtype=np.intp)
