"""The end of a training run: nominal trajectories, the pictures, and learned.npz.

- the deterministic policy's nominal run, recorded at 1 ms (CoM, joints and the CoM
  velocity commands, from the controller's CoM estimate the policy saw), goes into
  learned.npz with the feedback table (:mod:`.export`);
- ``learning_curve.png`` (reward) and ``momentum_curve.png`` (ball momentum), as
  the paper's Fig. 5: mean over runs of a 50-episode moving average;
- ``policy.png``, the mean policy over (CoM x, t), as Fig. 6;
- ``com_trajectories.png``, CoM x of the learned policy from several initial CoM
  offsets against the initial policy's, as Fig. 8. Every run starts from the same
  posture; the offset along psi (x: sin(psi) of it) is reached while the controller
  settles, before the first decision at t_start, which the figure marks.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hoapstack.learning.evaluate import initial_policy
from hoapstack.learning.export import decision_commands, feedback_table, save_learned
from hoapstack.learning.policy import GaussianPolicy
from hoapstack.learning.rollout import EnvSpec, Job, PoolFactory, local_pool
from hoapstack.wholebody.references import PSI_DIR

STARTS = (-0.02, -0.01, 0.0, 0.01, 0.02)  # initial CoM offsets along psi [m] for Fig. 8


def finish(out, run_dir, policy: GaussianPolicy, spec: EnvSpec, runs_returns: list[list[float]],
           runs_momentum: list[list[float]], meta: dict, workers: int = 1,
           starts: tuple[float, ...] = STARTS, pool: PoolFactory = local_pool) -> dict:
    """Record, plot and export; returns a summary of what was written and measured."""
    from hoapstack.learning import plots  # matplotlib: only when a run is finished

    run_dir = Path(run_dir)
    init = initial_policy(policy.features)
    jobs = [Job(init, False, 0, {"com_offset": 0.0}, record=True),
            Job(policy, False, 0, {"com_offset": 0.0}, record=True)]
    others_at = [d for d in starts if d != 0.0]
    jobs += [Job(policy, False, 0, {"com_offset": d}, record=True) for d in others_at]
    with pool(spec, workers) as executor:
        eps = executor.run(jobs)
    base, nominal, others = eps[0], eps[1], eps[2:]
    trace = nominal.info["trace"]
    task = nominal.info.get("task", {})
    path = save_learned(out, policy, nominal_t=trace["t"], nominal_com=trace["com"],
                        nominal_q=trace["q"], nominal_q_target=trace["q_target"],
                        joint_names=trace["joint_names"], task=task,
                        nominal_command=decision_commands(policy, trace["com_x"], task),
                        meta=meta | {"momentum_initial": base.momentum,
                                     "momentum_nominal": nominal.momentum})
    plots.learning_curve(run_dir / "learning_curve.png", runs_returns, baseline=base.ret,
                         title=f"{meta.get('algo', '')}: reward per episode")
    plots.learning_curve(run_dir / "momentum_curve.png", runs_momentum,
                         ylabel="ball momentum [kg m/s]", baseline=base.momentum,
                         title=f"{meta.get('algo', '')}: ball momentum per episode")
    com, t, _ = feedback_table(policy)
    plots.policy_heat_map(run_dir / "policy.png", policy, com, t)
    start_offsets = [0.0, *others_at]
    from_starts = list(zip(start_offsets, [nominal, *others], strict=True))
    plot_from_starts(run_dir / "com_trajectories.png", base, from_starts, task)
    return {"out": str(path), "run_dir": str(run_dir),
            "momentum_initial": base.momentum, "momentum_learned": nominal.momentum,
            "fell_learned": nominal.fell,
            "momentum_from_starts": {f"{d:+.3f}": ep.momentum for d, ep in from_starts},
            "fell_from_starts": {f"{d:+.3f}": ep.fell for d, ep in from_starts}}


def plot_from_starts(path, base, from_starts: list[tuple[float, Any]], task: dict) -> Path:
    """Fig. 8 from the initial policy's episode ``base`` and the learned policy's episodes
    ``(offset [m], episode)``: each labelled by the offset it settles to, with t_start."""
    from hoapstack.learning import plots

    lines = [(base.info["trace"]["t"], base.info["trace"]["com_x"], "initial policy")]
    for d, ep in from_starts:
        offset = f"offset {d * 1000:+.0f} mm along psi (x {d * PSI_DIR[0] * 1000:+.1f})"
        lines.append((ep.info["trace"]["t"], ep.info["trace"]["com_x"],
                      f"learned, {offset}: {ep.momentum:.4f} kg m/s"))
    t_start = task.get("task", {}).get("t_start")
    return plots.com_trajectories(path, lines, t_hit=task.get("t_b"), t_start=t_start)


def mean_recent(values, n: int = 50) -> float:
    return float(np.mean(values[-n:])) if len(values) else float("nan")


def median_run(runs: list, score) -> Any:
    """The run whose ``score`` is the median of all runs (the lower middle one of an even
    count): what a multi-run exports, so one lucky seed does not stand for the learner."""
    ranked = sorted(runs, key=score)
    return ranked[(len(ranked) - 1) // 2]
