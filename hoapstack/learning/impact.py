"""The learned punch from the centre start: the momentum ratio and the CoM at the impact.

The paper compares the learned policy with keeping the CoM at its initial point, and
describes the strategy it learned (Fig. 8): the CoM "tends to move backward ... then
accelerates and propels the CoM forward, achieving high velocity when its position is about
0.02 m" when the fist hits. :func:`centre_start` runs both deterministic policies once from
the centre start (CoM offset 0; deterministic, so one run each) on the learned file's task
and reports:

- ``ratio``: learned / initial momentum (inf when the still robot misses the ball);
- ``impact_t`` [s]: the first fist-ball contact of the learned run (None: it missed);
- ``impact_com_x`` [m]: the true CoM's forward (world x) displacement at the impact from
  where it stood at the first decision, ``t_start``;
- ``impact_com_v`` [m/s]: its forward speed there, over the 10 ms before the contact;
- ``moves_back_first``: whether the CoM went more than :data:`BACK_MM` behind its place at
  the first decision between that decision and the impact.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hoapstack.constants import TICK
from hoapstack.learning.evaluate import initial_policy, learned_task
from hoapstack.learning.rollout import Job, local_pool

BACK_MM = 1.0  # [mm] behind the first decision's CoM x counts as "moves back first"
SPEED_TICKS = 10  # [ticks] the forward speed at the impact: over the last 10 ms


def impact_figures(trace: dict, impact_t: float | None, t_start: float) -> dict:
    """CoM x displacement, speed and "moved back" at the impact, from a recorded trace
    (``t`` (N,), ``com`` (N, 3) world; module docstring)."""
    t, x = np.asarray(trace["t"]), np.asarray(trace["com"])[:, 0]
    k0 = int(np.searchsorted(t, t_start - 1e-9))
    if impact_t is None:
        return {"impact_t": None, "impact_com_x": None, "impact_com_v": None,
                "moves_back_first": None}
    k = min(int(np.searchsorted(t, impact_t - 1e-9)), len(t) - 1)
    j = max(k - SPEED_TICKS, 0)
    behind = x[k0:k + 1] - x[k0]
    return {"impact_t": float(impact_t), "impact_com_x": float(x[k] - x[k0]),
            "impact_com_v": float((x[k] - x[j]) / ((k - j) * TICK)) if k > j else 0.0,
            "moves_back_first": bool(behind.size and behind.min() < -BACK_MM * 1e-3)}


def centre_start(path: str | Path, model_error: object = "nominal") -> dict:
    """Both policies of the learned file ``path`` once from the centre start, with the
    controller's model wrong by ``model_error`` (module docstring)."""
    policy, spec = learned_task(path, model_error=model_error)
    jobs = [Job(initial_policy(policy.features), False, 0, {"com_offset": 0.0}),
            Job(policy, False, 0, {"com_offset": 0.0}, record=True)]
    with local_pool(spec, 1) as executor:
        still, learned = executor.run(jobs)
    t_start = float(learned.info["task"]["task"]["t_start"])
    ratio = learned.momentum / still.momentum if still.momentum > 0 else float("inf")
    return {"momentum_initial": still.momentum, "momentum_learned": learned.momentum,
            "ratio": ratio, "fell": learned.fell,
            **impact_figures(learned.info["trace"], learned.info.get("impact_t"), t_start)}
