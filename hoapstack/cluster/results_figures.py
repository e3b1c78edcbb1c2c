"""The pictures of ``hoapstack results --figures``: the paper's Fig. 5 and 8, from shipped runs.

- ``fig5_momentum.png`` and ``fig5_reward.png``: per condition, the mean over its runs of the
  50-episode moving average of the ball momentum (the reward), with a band of +- one standard
  deviation over the runs, to the last episode every run has done (the paper's Fig. 5: 5 runs,
  levelling off around 2000 episodes);
- ``fig8_<condition>.png``: the CoM x of the condition's median learned file (the export's
  ``learned/``) from several initial CoM offsets, against the initial policy (the paper's
  Fig. 8: the CoM moves back, then forward, to about +0.02 m at the hit). Six simulated
  episodes per file.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from hoapstack.cluster.results import load
from hoapstack.learning.report import STARTS


def draw(folder: Path, out: Path, progress: Callable[[str], None] = lambda text: None
         ) -> list[Path]:
    """Write Fig. 5 and every condition's Fig. 8 of the results ``folder`` into ``out``."""
    from hoapstack.learning import plots  # matplotlib: only here

    out.mkdir(parents=True, exist_ok=True)
    _, index, arrays = load(folder)
    momentum: dict[str, list[list[float]]] = {}
    reward: dict[str, list[list[float]]] = {}
    for run in index["runs"]:
        momentum.setdefault(run["condition"], []).append(list(arrays[run["name"]]["momentum"]))
        reward.setdefault(run["condition"], []).append(list(arrays[run["name"]]["returns"]))
    written = [
        plots.condition_curves(out / "fig5_momentum.png", momentum,
                               title="ball momentum (paper Fig. 5: levels off near 2000)"),
        plots.condition_curves(out / "fig5_reward.png", reward, ylabel="reward per episode",
                               title="reward per episode (paper Fig. 5)"),
    ]
    for condition, run_name in index.get("learned", {}).items():
        stem = run_name.rsplit("_seed", 1)[0]
        progress(f"Fig. 8 of {condition}: {len(STARTS) + 1} episodes")
        written.append(fig8(folder / "learned" / f"{stem}.npz", out / f"fig8_{stem}.png",
                            _model_error(index, run_name)))
    return written


def _model_error(index: dict, run_name: str) -> str:
    """The controller's model error of a run (its condition names it, e.g. ``model_error=x``)."""
    for run in index["runs"]:
        if run["name"] == run_name:
            for part in run["condition"].split():
                if part.startswith("model_error="):
                    return part.split("=", 1)[1]
    return "nominal"


def fig8(learned: Path, path: Path, model_error: str = "nominal") -> Path:
    """CoM x of the learned file's policy from :data:`~hoapstack.learning.report.STARTS`
    against the initial policy's, with the planned impact marked."""
    from hoapstack.learning import plots
    from hoapstack.learning.evaluate import initial_policy, learned_task
    from hoapstack.learning.rollout import Job, local_pool

    policy, spec = learned_task(learned, model_error=model_error)
    jobs = [Job(initial_policy(policy.features), False, 0, {"com_offset": 0.0}, record=True)]
    jobs += [Job(policy, False, 0, {"com_offset": d}, record=True) for d in STARTS]
    with local_pool(spec, 1) as executor:
        still, *learned_eps = executor.run(jobs)
    lines = [(still.info["trace"]["t"], still.info["trace"]["com_x"], "initial policy")]
    for d, ep in zip(STARTS, learned_eps, strict=True):
        lines.append((ep.info["trace"]["t"], ep.info["trace"]["com_x"],
                      f"learned, offset {d * 1000:+.0f} mm: {ep.momentum:.4f} kg m/s"))
    return plots.com_trajectories(path, lines, t_hit=still.info["task"].get("t_b"))
