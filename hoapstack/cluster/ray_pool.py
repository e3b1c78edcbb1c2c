"""Rollouts on a Ray cluster: actors that keep their environment between episodes.

A :class:`RayPool` of ``workers`` actors (each reserves ``cpus_per_worker`` CPUs, spread
over the nodes) hands out one job per idle actor and collects the episodes in job order.
An actor lost with its node (or its process) takes its episode with it: the episode is
queued again for the next idle actor and a replacement actor is started, which joins
as soon as the cluster has room for it. Ray's own actor restart is not used: a restarted
actor waits for a CPU on a full cluster, and its retried episode would wait with it;
the surviving actors run the re-queued episode instead. An episode whose actor dies
``max_tries`` times counts as a failed one, as in the local pool.

The episodes are the local pool's (:func:`~hoapstack.learning.rollout.run_episode` with
the job's seed on a freshly reset robot), so a run gives the same ``learned.npz`` on
either executor.
"""

from __future__ import annotations

import logging
import os
import sys
from collections import deque
from typing import Any

import ray
from ray.exceptions import RayError, RayTaskError

from hoapstack.learning.rollout import EnvSpec, Episode, Job, crashed_episode, run_episode

WAIT_WARNING_S = 60.0  # a pool that waited this long for any result says why


class RolloutActor:
    """One rollout worker on the cluster: builds its environment once."""

    def __init__(self, spec: EnvSpec):
        self.env = spec.make()

    def where(self) -> dict:
        """The node and process this actor runs in."""
        return {"node_id": ray.get_runtime_context().get_node_id(), "pid": os.getpid()}

    def run(self, job: Job) -> Episode:
        return run_episode(self.env, job)


def connect(address: str | None) -> bool:
    """Join the cluster at ``address`` (None: "auto") unless already; True if joined now."""
    if ray.is_initialized():
        return False
    ray.init(address=address or "auto", logging_level=logging.WARNING, log_to_driver=False,
             configure_logging=True)
    return True


class RayPool:
    """Runs jobs on ``workers`` Ray actors, results in job order.

    Args:
        spec: the environment each actor builds.
        workers: actors.
        address: the cluster (see :class:`~hoapstack.cluster.executors.ExecutorChoice`).
        cpus_per_worker: CPUs each actor reserves.
        max_tries: times an episode may lose its actor before it counts as failed.
        crash_return: the return of a failed episode (the task's fall penalty).
    """

    def __init__(self, spec: EnvSpec, workers: int = 1, address: str | None = None,
                 cpus_per_worker: float = 1.0, max_tries: int = 3, crash_return: float = -5.0):
        self.spec, self.workers = spec, max(1, int(workers))
        self.cpus, self.max_tries, self.crash_return = cpus_per_worker, max_tries, crash_return
        self.lost = 0       # episodes re-run because their actor died
        self.replaced = 0   # actors started in place of lost ones
        self.failed = 0     # episodes counted as failed
        self._owns_ray = connect(address)
        self._actor_class = ray.remote(RolloutActor)
        self._idle: list[Any] = []
        self._starting: dict[Any, Any] = {}   # ready ref -> actor not yet ready
        self._all: list[Any] = []
        for _ in range(self.workers):
            self._start_actor()

    def _start_actor(self) -> None:
        actor = self._actor_class.options(num_cpus=self.cpus, scheduling_strategy="SPREAD",
                                          max_restarts=0, max_task_retries=0).remote(self.spec)
        self._all.append(actor)
        self._starting[actor.where.remote()] = actor  # type: ignore[attr-defined]

    def _replace(self, actor) -> None:
        ray.kill(actor, no_restart=True)
        self._all.remove(actor)
        self.replaced += 1
        self._start_actor()

    def placement(self) -> list[dict]:
        """Where the ready actors run (node id, pid), after waiting for all to start."""
        refs = list(self._starting)
        for ref in refs:
            self._idle.append(self._starting.pop(ref))
            ray.get(ref)
        return ray.get([a.where.remote() for a in self._all])

    def run(self, jobs: list[Job]) -> list[Episode]:
        """Episodes of ``jobs``, in order."""
        results: list[Episode | None] = [None] * len(jobs)
        tries = [0] * len(jobs)
        queue = deque(range(len(jobs)))
        inflight: dict[Any, tuple[int, Any]] = {}
        while queue or inflight:
            while queue and self._idle:
                i, actor = queue.popleft(), self._idle.pop()
                inflight[actor.run.remote(jobs[i])] = (i, actor)
            ready, _ = ray.wait([*inflight, *self._starting], num_returns=1,
                                timeout=WAIT_WARNING_S)
            if not ready:
                print(f"waiting for the Ray cluster: {len(self._starting)} rollout actor(s) "
                      f"need {self.cpus:g} CPU(s) each and none is free", file=sys.stderr)
                continue
            ref = ready[0]
            if ref in self._starting:
                self._started(ref)
                continue
            i, actor = inflight.pop(ref)
            try:
                results[i] = ray.get(ref)
                self._idle.append(actor)
            except RayTaskError as err:  # the episode's own code raised: not a lost node
                raise err.as_instanceof_cause() from None
            except RayError as err:
                self._lost(jobs[i], i, tries, results, queue, err)
                self._replace(actor)
        return results  # type: ignore[return-value]

    def _started(self, ref) -> None:
        actor = self._starting.pop(ref)
        try:
            ray.get(ref)
            self._idle.append(actor)
        except RayTaskError as err:  # the environment cannot be built: a real error
            raise err.as_instanceof_cause() from None
        except RayError:
            self._replace(actor)

    def _lost(self, job: Job, i: int, tries: list[int], results: list, queue: deque,
              err: Exception) -> None:
        self.lost += 1
        tries[i] += 1
        if tries[i] > self.max_tries:
            print(f"episode with seed {job.seed} lost its Ray actor {tries[i]} times; counted "
                  f"as a failed episode", file=sys.stderr)
            results[i] = crashed_episode(self.crash_return)
            self.failed += 1
            return
        print(f"a Ray rollout actor was lost ({type(err).__name__}); re-running the episode "
              f"with seed {job.seed} on another actor", file=sys.stderr)
        queue.appendleft(i)

    def close(self) -> None:
        for actor in self._all:
            ray.kill(actor, no_restart=True)
        self._all, self._idle, self._starting = [], [], {}
        if self._owns_ray:
            ray.shutdown()
            self._owns_ray = False

    def __enter__(self) -> RayPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
