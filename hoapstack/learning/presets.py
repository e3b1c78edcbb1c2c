"""Named punching tasks: the decision window, the punch's timing and stroke, the ball's stance.

A preset is data only (the CLI builds its choices from :data:`TASKS` without loading the
simulation); :func:`hoapstack.learning.task.punch_spec` turns one into the environment, and
the RBF grid spans its decision window in t.

``default`` is the compressed task the results in docs/learning.md were made with: punch
raised 0.1-0.9 s, struck from t_a = 1.3 s (:data:`~hoapstack.learning.task.TASK_PUNCH`),
decisions 0.5-1.9 s. ``short`` is the tests' episode.

``paper`` is the paper's task as far as its text allows (Matsubara et al. 2008, sec. 5-6;
docs/learning.md, "The paper preset"):

- Time. Decisions and the RBF grid over t in (0.5, 4.0) s, the paper's grid. The paper
  prints "t_a = 3.5" and "while 0 < t < 3.5 the target is constant p", which cannot both
  hold with its Fig. 7 (the last snapshots at 2.16 and 2.33 s show the strike) and with a
  grid that ends at 4.0 s; the held value must be q (the sinusoid's value at t_a), not p.
  The two last snapshots are 0.17 s apart, a quarter period of f = 1.5 Hz (0.167 s): the
  stroke runs from t_a = 2.16 s out to its peak at 2.33 s. With the ball at 80 % of the
  stroke the still robot's impact is planned at t_a + asin(0.8) / (2 pi f) = 2.26 s. The
  arm is raised as the controller's default punch does, 0.3-1.5 s.
- Stroke. p = 0.03 m and f = 1.5 Hz as printed. q = 0.21 m "in the base frame" cannot be
  the torso (waist) frame of this model: the fully stretched fist reaches x = 0.213 m
  there (shoulder at x = -0.034 m, arm 0.247 m), so q + p = 0.24 m is out of reach and
  q = 0.21 m itself is a straight arm. The pelvis frame is the same frame here (the waist
  joint sits at the torso origin, at 0 rad in the crouched stance). Read as measured from
  the ground point between the feet (the world origin of the crouched start), the stroke
  fits: the torso origin stands 0.0315 m in front of it, pitched 0.035 rad forward, so the
  target x = 0.21 m there is x = 0.1765 m in the torso frame at the fist's height
  (z = 0.06 m), and the peak q + p is 0.2065 m, 4.7 mm inside the reach there (elbow
  bent 23 deg).
  The target is tracked in the torso frame, so it moves with the body as the paper's does.
- Ball. Still at 80 % of the stroke (``contact_fraction`` 0.8, the paper's "end of the still
  robot's reach"), but placed from the still robot's stance at that moment
  (``ball_stance = "contact"``, :mod:`hoapstack.wholebody.stance`): reaching out to the
  contact point x = 0.2005 m moves the torso back 7.3 mm, more than the 6 mm (0.2 p) left
  of the stroke after it, so a ball placed from the crouched start (as the default task's
  is) would stand beyond the still robot's reach. On DART the still robot then meets the
  ball at 2.262 s (planned 2.258 s), its torso within 0.2 mm of the predicted stance.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True, slots=True)
class TaskPreset:
    """A named task.

    Attributes:
        t_start, t_end: the decision window [s] (also the RBF grid's range in t).
        punch: :class:`~hoapstack.wholebody.punch.PunchParams` fields (empty: the task's
            default punch, :data:`~hoapstack.learning.task.TASK_PUNCH`).
        task: further :class:`~hoapstack.learning.task.TaskConfig` fields.
        controller: the ZMP law the task trains with, ``zmp_feedback`` (beta) and
            ``zmp_gain`` (k) of :class:`~hoapstack.wholebody.controller.ControllerConfig`
            (empty: the controller's defaults, beta 0.25 and k 0.05); an explicit
            ``--zmp-feedback`` replaces beta.
    """

    t_start: float
    t_end: float
    punch: dict = field(default_factory=dict)
    task: dict = field(default_factory=dict)
    controller: dict = field(default_factory=dict)


PAPER_PUNCH = {"pre_punch": (0.1765, -0.10, 0.06), "t_raise": 0.3, "raise_duration": 1.2,
               "t_a": 2.16, "p": 0.03, "frequency": 1.5}
"""The paper preset's punch (module docstring); the return after the peak is the default's."""

PAPER_LAW = {"zmp_feedback": 1.0, "zmp_gain": 0.01}
"""The paper preset's ZMP law (docs/paper_pilot.md): the paper's measured-ZMP law (eqs. 3-4,
beta = 1) with K = k f_z dt^2 / (z_CoM - z_OZMP) at k = 0.01 per 1 ms tick, the smallest
change from the paper's K (k = 1) with which the still robot stands on DART."""

TASKS: dict[str, TaskPreset] = {
    # the default task (docs/learning.md: compressed against the paper's timing)
    "default": TaskPreset(0.5, 1.9),
    # the tests' short episode: punch 0.4 s earlier, 1.2 s long (a third faster to run)
    "short": TaskPreset(0.3, 1.2, {"t_raise": 0.1, "raise_duration": 0.6, "t_a": 0.9}),
    # the paper's timing and stroke (module docstring)
    "paper": TaskPreset(0.5, 4.0, PAPER_PUNCH, {"ball_stance": "contact"}, PAPER_LAW),
}
DEFAULT_TASK = "default"
