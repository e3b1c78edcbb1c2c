"""Rollout throughput of the executors (``hoapstack bench train``).

Example::

    from hoapstack.bench.train import format_report, measure
    print(format_report(measure(("local", "ray"), episodes=8)))

For each executor and each worker count (1, then 2) a pool is built and warmed up (one
episode per worker: the workers start, build their DART world and compile the kernels),
then the same ``episodes`` exploring episodes of the initial policy (seeds 0 ...) are
timed by the wall clock: episodes/s = episodes / wall time. Ray's overhead over the local
pool at the largest worker count is

.. math::  \\mathrm{overhead} = \\frac{t_\\mathrm{ray}}{t_\\mathrm{local}} - 1
           = \\frac{(\\mathrm{eps/s})_\\mathrm{local}}{(\\mathrm{eps/s})_\\mathrm{ray}} - 1,

the extra wall time per episode (the goal is <= 0.10). Scaling = eps/s at 2 workers over
eps/s at 1. Without ``address`` Ray runs a local instance with one CPU per worker. The
machine's other load shows in ``load_average``; the figures are wall-clock and move with it.
"""

from __future__ import annotations

import logging
import os
import secrets
import tempfile
import time

from hoapstack.bench import Progress
from hoapstack.cluster.executors import ExecutorChoice
from hoapstack.learning.policy import GaussianPolicy
from hoapstack.learning.rollout import EnvSpec, Job
from hoapstack.learning.train import TrainConfig


def _spec() -> tuple[EnvSpec, TrainConfig]:
    """The short task (the sweep's "short" preset) on DART."""
    from hoapstack.cluster.sweep import Point, Settings, Sweep

    sweep = Sweep({"tasks": ["short"]}, Settings(workers=1, cma_popsize=2))
    cfg = sweep.config(Point(task="short", episodes=2))
    return cfg.env, cfg


def _private_token() -> str | None:
    """A fresh token for the local instance, in a temporary file (Ray would otherwise write
    one into ~/.ray), unless the environment already names one; the file's path."""
    if os.environ.get("RAY_AUTH_TOKEN") or os.environ.get("RAY_AUTH_TOKEN_PATH"):
        return None
    fd, path = tempfile.mkstemp(prefix="hoapstack-ray-token-")
    os.write(fd, secrets.token_hex(32).encode())
    os.close(fd)
    os.environ["RAY_AUTH_TOKEN_PATH"] = path
    return path


def _time_pool(choice: ExecutorChoice, spec: EnvSpec, jobs: list[Job], workers: int,
               progress: Progress | None) -> dict:
    with choice.factory()(spec, workers) as pool:
        pool.run(jobs[:workers])  # warm-up: start, build the worlds, compile
        t0 = time.perf_counter()
        eps = pool.run(jobs)
        wall = time.perf_counter() - t0
    if progress is not None:
        progress.update(1)
    return {"workers": workers, "episodes": len(jobs), "wall_s": wall,
            "episodes_per_s": len(jobs) / wall, "returns": [e.ret for e in eps]}


def measure(executors: tuple[str, ...] = ("local", "ray"), episodes: int = 8,
            workers: tuple[int, ...] = (1, 2), address: str | None = None,
            progress: Progress | None = None) -> dict:
    """Episodes/s per executor and worker count, scaling and Ray's overhead."""
    spec, cfg = _spec()
    policy = GaussianPolicy(cfg.features(), cfg.sigma)  # theta = 0, exploring with sigma
    jobs = [Job(policy, True, seed) for seed in range(episodes)]
    started_ray, token = False, None
    if "ray" in executors and address is None:
        import ray  # a local instance: one CPU per worker

        if not ray.is_initialized():
            token = _private_token()
            ray.init(num_cpus=max(workers), include_dashboard=False, logging_level=logging.WARNING,
                     log_to_driver=False)
            started_ray = True
    out: dict = {"load_average": list(os.getloadavg()), "cpus": os.cpu_count(),
                 "task": "short (1.2 s episodes) on DART", "episodes": episodes}
    try:
        for name in executors:
            choice = ExecutorChoice(name, address)
            runs = [_time_pool(choice, spec, jobs, w, progress) for w in workers]
            rate = {r["workers"]: r["episodes_per_s"] for r in runs}
            out[name] = {"runs": runs, "episodes_per_s": rate,
                         "scaling": rate[max(workers)] / rate[min(workers)]}
    finally:
        if started_ray:
            import ray
            ray.shutdown()
        if token is not None:
            os.unlink(token)
            del os.environ["RAY_AUTH_TOKEN_PATH"]
    if "local" in out and "ray" in out:
        w = max(workers)
        out["overhead"] = out["local"]["episodes_per_s"][w] / out["ray"]["episodes_per_s"][w] - 1
        out["same_episodes"] = all(a["returns"] == b["returns"] for a, b in
                                   zip(out["local"]["runs"], out["ray"]["runs"], strict=True))
    out["load_average_after"] = list(os.getloadavg())
    return out


def format_report(out: dict) -> str:
    lines = [f"rollout throughput, {out['task']}, {out['episodes']} episodes per timing "
             f"(load average {out['load_average'][0]:.2f} -> {out['load_average_after'][0]:.2f}, "
             f"{out['cpus']} CPUs)"]
    for name in ("local", "ray"):
        if name not in out:
            continue
        rates = ", ".join(f"{w} worker(s) {r:.3f} eps/s" for w, r in
                          out[name]["episodes_per_s"].items())
        lines.append(f"  {name:5s}: {rates}; scaling {out[name]['scaling']:.2f}x")
    if "overhead" in out:
        lines.append(f"  Ray overhead over the local pool: {out['overhead'] * 100:+.1f} % "
                     f"(goal <= 10 %); same episodes: {out['same_episodes']}")
    return "\n".join(lines)
