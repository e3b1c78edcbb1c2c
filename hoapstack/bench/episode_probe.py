"""Time training episodes of one hoapstack source tree (run by :mod:`.baseline` as a script).

This file is run as ``python -c <its text> TREE EPISODES [PHYSICS_DT]`` with ``TREE`` first
on ``PYTHONPATH``, so the tree timed is the one imported, whatever revision it is: it only
uses what every revision since the layout issue has (``PunchEnv()``, ``TrainConfig``'s
features and sigma, ``GaussianPolicy``, ``Job``, ``run_episode``) and imports the tree's
``hoapstack`` inside :func:`main`, never at the top.

It runs one untimed episode (the kernels load, the caches fill), then ``EPISODES``
exploring episodes of the initial policy (theta = 0, seeds 0, 1, ...) on the default task,
on ``PHYSICS_DT`` or else the tree's training step (``constants.TRAINING_PHYSICS_DT``; a
tree without it trained on its backend's default), and prints one JSON line: each
episode's CPU time (``time.process_time``: this process on every core, so BLAS threads
count too) and wall time [s], and its return (the same returns on two trees mean the same
episodes were timed). """

from __future__ import annotations

import json
import sys
import time
from pathlib import Path


def training_step() -> float:
    """The imported tree's training step [s]: ``hoapstack.constants.TRAINING_PHYSICS_DT``, or
    0 (its backend's default) for a tree from before it (2b8d986 has no constants module)."""
    import importlib

    try:
        constants = importlib.import_module("hoapstack.constants")
    except ImportError:
        return 0.0
    return float(getattr(constants, "TRAINING_PHYSICS_DT", 0.0))


def main(argv: list[str]) -> dict:
    tree, episodes = Path(argv[0]).resolve(), int(argv[1])
    import hoapstack

    imported = Path(hoapstack.__file__).resolve()
    if tree not in imported.parents:
        raise SystemExit(f"episode probe: imported {imported}, not the tree {tree}")
    from hoapstack.learning.policy import GaussianPolicy
    from hoapstack.learning.rollout import Job, run_episode
    from hoapstack.learning.task import PunchEnv
    from hoapstack.learning.train import TrainConfig

    physics_dt = float(argv[2]) if len(argv) > 2 else training_step()
    cfg = TrainConfig()
    policy = GaussianPolicy(cfg.features(), cfg.sigma)
    env = PunchEnv(backend_options={"physics_dt": physics_dt}) if physics_dt else PunchEnv()
    run_episode(env, Job(policy, True, 10_000))  # untimed: kernels loaded, caches filled
    cpu, wall, returns = [], [], []
    for seed in range(episodes):
        c0, w0 = time.process_time(), time.perf_counter()
        episode = run_episode(env, Job(policy, True, seed))
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
        returns.append(episode.ret)
    env.close()
    return {"tree": str(tree), "physics_dt": physics_dt, "cpu_s": cpu, "wall_s": wall,
            "returns": returns}


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1:])))
