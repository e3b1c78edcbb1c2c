"""Episodes: one run of a policy in an environment, and a pool that runs many in parallel.

A :class:`RolloutPool` runs jobs in worker processes (``spawn``: each builds its
own environment, no simulator state is shared). A worker that dies (segfault,
out of memory, killed) breaks the pool, and every job in flight fails with it; the
pool is rebuilt and the jobs that had no result yet are run again one at a time, so
that a crash names its job; a job that crashes its worker alone more than
``max_restarts`` times counts as a failed episode (no transitions, the return
``crash_return``, ``fell``), so training goes on. Results come
back in job order whatever the finishing order, and every episode's randomness
comes from its own seed, so a run does not depend on scheduling.
"""

from __future__ import annotations

import importlib
import multiprocessing as mp
import sys
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from hoapstack.exceptions import HoapError
from hoapstack.learning.learners.actor_critic import Transition
from hoapstack.learning.policy import GaussianPolicy


class RolloutError(HoapError):
    """Rollouts that cannot be set up (an unknown environment)."""


ENVS: dict[str, str] = {
    "punch": "hoapstack.learning.task:PunchEnv",
    "pointmass": "hoapstack.learning.pointmass:PointMassEnv",
}
"""The environments by kind: ``kind -> "module:class"`` (imported when built)."""


@dataclass(frozen=True, slots=True)
class EnvSpec:
    """What environment to build, picklable so that workers can build their own.

    Attributes:
        kind: a key of :data:`ENVS`: "punch" (:mod:`hoapstack.learning.task`) or
            "pointmass" (:mod:`.pointmass`).
        options: keyword arguments of the environment's constructor.
        backend: the registered backend the environment runs on (passed as its
            ``backend`` argument), None for an environment without one.
        target: the backend's ``"module:Class"``: a worker whose registry lacks a
            run-time registration registers it again (:func:`for_backend` fills it in).
    """

    kind: str = "punch"
    options: dict = field(default_factory=dict)
    backend: str | None = None
    target: str | None = None

    @classmethod
    def for_backend(cls, kind: str, options: dict, backend: str) -> EnvSpec:
        """A spec of ``kind`` on ``backend``, carrying its registry target."""
        from hoapstack.hal.registry import target
        return cls(kind, options, backend, target(backend))

    def make(self) -> Any:
        """A new environment (registers the backend's target first, if carried)."""
        try:
            where = ENVS[self.kind]
        except KeyError:
            raise RolloutError(f"unknown environment kind {self.kind!r}; valid: "
                               f"{', '.join(ENVS)}") from None
        options = dict(self.options)
        if self.backend is not None:
            if self.target is not None:
                from hoapstack.hal.registry import register
                register(self.backend, self.target)
            options["backend"] = self.backend
        module, _, name = where.partition(":")
        return getattr(importlib.import_module(module), name)(**options)


@dataclass(frozen=True, slots=True)
class Job:
    """One episode to run: the policy, whether to explore, the seed, reset options."""

    policy: GaussianPolicy
    explore: bool
    seed: int
    reset_options: dict | None = None
    record: bool = False


@dataclass(frozen=True, slots=True)
class Episode:
    """What one episode gave.

    Attributes:
        x, a, c, x_next, terminal: per-decision arrays (T, 2), (T,), (T,), (T, 2), (T,).
        ret: sum of rewards.
        momentum: the ball's momentum [kg m/s] (the evaluation measure).
        fell: whether the episode ended in a fall.
        info: the environment's last info (e.g. a recorded trace).
    """

    x: np.ndarray
    a: np.ndarray
    c: np.ndarray
    x_next: np.ndarray
    terminal: np.ndarray
    ret: float
    momentum: float
    fell: bool
    info: dict

    def transitions(self) -> list[Transition]:
        return [Transition(self.x[i], float(self.a[i]), float(self.c[i]), self.x_next[i],
                           bool(self.terminal[i])) for i in range(len(self.a))]


def run_episode(env, job: Job) -> Episode:
    """Run one episode: a_t ~ pi(. | x_t) when exploring, else a_t = mu(x_t).

    The action sent is clipped to the action space; the unclipped sample is what
    is recorded, since it is the one the policy's log-probability is about.
    """
    rng = np.random.default_rng(job.seed)
    options = dict(job.reset_options or {})
    if job.record:
        options["record"] = True
    obs, info = env.reset(seed=job.seed, options=options or None)
    xs, acts, rews, nxt, terms = [], [], [], [], []
    lo, hi = float(env.action_space.low[0]), float(env.action_space.high[0])
    while True:
        a = job.policy.sample(obs, rng) if job.explore else job.policy.mean(obs)
        obs2, r, terminated, truncated, info = env.step(np.array([min(max(a, lo), hi)]))
        xs.append(np.array(obs, dtype=float))
        acts.append(a)
        rews.append(float(r))
        nxt.append(np.array(obs2, dtype=float))
        terms.append(bool(terminated or truncated))
        obs = obs2
        if terminated or truncated:
            break
    return Episode(np.array(xs), np.array(acts), np.array(rews), np.array(nxt), np.array(terms),
                   float(sum(rews)), float(info.get("momentum", 0.0)),
                   bool(info.get("fell", False)), info)


_ENV = None


def _init_worker(spec: EnvSpec) -> None:
    global _ENV
    _ENV = spec.make()


def _run_job(job: Job) -> Episode:
    return run_episode(_ENV, job)


def crashed_episode(ret: float) -> Episode:
    """The stand-in for an episode that kept killing its worker."""
    empty2 = np.zeros((0, 2))
    return Episode(empty2, np.zeros(0), np.zeros(0), empty2, np.zeros(0, dtype=bool), ret, 0.0,
                   True, {"crashed": True, "end_reason": "worker crashed"})


class Executor(Protocol):
    """What runs episodes: ``run(jobs)`` gives their episodes in job order.

    Every episode's randomness comes from its job's seed and each one builds a fresh
    robot on reset, so a learner's result does not depend on which executor ran its
    jobs, nor where. Implementations: :class:`RolloutPool` (local processes, the
    default) and ``hoapstack.cluster.ray_pool.RayPool`` (actors on a Ray cluster).
    """

    def run(self, jobs: list[Job]) -> list[Episode]: ...

    def close(self) -> None: ...

    def __enter__(self) -> Executor: ...

    def __exit__(self, *exc) -> None: ...


class PoolFactory(Protocol):
    """Makes the executor of a run: ``factory(spec, workers)``."""

    def __call__(self, spec: EnvSpec, workers: int) -> Executor: ...


def local_pool(spec: EnvSpec, workers: int) -> RolloutPool:
    """The default executor: :class:`RolloutPool` (nothing else starts)."""
    return RolloutPool(spec, workers)


class RolloutPool:
    """Runs jobs in ``workers`` processes (or in this process when workers == 1).

    Args:
        spec: the environment each worker builds.
        workers: processes.
        max_restarts: re-runs of a job whose worker died, before it counts as failed.
        crash_return: the return of a failed episode (the task's fall penalty).
    """

    def __init__(self, spec: EnvSpec, workers: int = 1, max_restarts: int = 3,
                 crash_return: float = -5.0):
        self.spec, self.workers, self.max_restarts = spec, max(1, int(workers)), max_restarts
        self.crash_return = crash_return
        self.restarts = 0
        self.failed = 0
        self._env = spec.make() if self.workers == 1 else None
        self._pool: ProcessPoolExecutor | None = None

    def _executor(self) -> ProcessPoolExecutor:
        if self._pool is None:
            self._pool = ProcessPoolExecutor(self.workers, mp_context=mp.get_context("spawn"),
                                             initializer=_init_worker, initargs=(self.spec,))
        return self._pool

    def run(self, jobs: list[Job]) -> list[Episode]:
        """Episodes of ``jobs``, in order."""
        if self._env is not None:
            return [run_episode(self._env, job) for job in jobs]
        results: list[Episode | None] = [None] * len(jobs)
        tries = [0] * len(jobs)
        isolate = False  # after a crash: one job at a time, so the next crash has one suspect
        while any(r is None for r in results):
            todo = [i for i, r in enumerate(results) if r is None]
            batch = todo[:1] if isolate else todo
            futures = {i: self._executor().submit(_run_job, jobs[i]) for i in batch}
            broken = False
            for i, fut in futures.items():
                try:
                    results[i] = fut.result()
                except BrokenProcessPool:
                    broken = True
                    if len(futures) == 1:  # it ran alone: it is the one that crashed
                        tries[i] += 1
                    if tries[i] > self.max_restarts:
                        print(f"episode with seed {jobs[i].seed} crashed its worker "
                              f"{tries[i]} times; counted as a failed episode", file=sys.stderr)
                        results[i] = crashed_episode(self.crash_return)
                        self.failed += 1
            if broken:
                print(f"rollout worker crashed; restarting the pool and re-running "
                      f"{sum(r is None for r in results)} episode(s) one at a time",
                      file=sys.stderr)
                self.restarts += 1
                isolate = True
                self._executor().shutdown(wait=False, cancel_futures=True)
                self._pool = None
        return results  # type: ignore[return-value]

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        if self._env is not None and hasattr(self._env, "close"):
            self._env.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()
