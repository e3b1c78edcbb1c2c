"""Training runs: either learner over parallel rollouts, with checkpoints and resume.

Actor-critic: the policy is snapshotted, ``workers`` exploring episodes run in
parallel with it (episode i seeded by (seed, i)), and the learner then applies
their transitions in episode order (:meth:`ActorCritic.learn_episode`). With one
worker this is the paper's online learner except that the policy used for
sampling is the one at the episode's start. CMA-ES: one generation of candidates
is one batch; each candidate is scored by one deterministic episode.

A checkpoint (``checkpoint.pkl`` in the run folder, written atomically after
every batch once ``checkpoint_every`` episodes have passed, and at the end) holds
the configuration, the learner's state and the history; a resumed run makes the
same decisions as an uninterrupted one with the same seed and worker count.
"""

from __future__ import annotations

import os
import pickle
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from hoapstack.exceptions import HoapError
from hoapstack.learning.features import RbfFeatures
from hoapstack.learning.learners.actor_critic import ActorCritic
from hoapstack.learning.learners.cmaes import Cmaes
from hoapstack.learning.policy import GaussianPolicy
from hoapstack.learning.rollout import EnvSpec, Episode, Executor, Job, PoolFactory, local_pool

CHECKPOINT = "checkpoint.pkl"
DEFAULT_EPISODES: dict[str, int] = {"ac": 300, "cmaes": 500}
"""The learners by name ("ac": the paper's actor-critic, "cmaes": CMA-ES), with the
episodes a run takes when not told (the actor-critic's 300 keep the README's main command
near 4 minutes on 2 cores; the paper trains 2000: :data:`PAPER_EPISODES`)."""
PAPER_EPISODES = 2000
ALGOS = tuple(DEFAULT_EPISODES)


class TrainError(HoapError):
    """A training run that cannot start or resume."""


@dataclass(frozen=True, slots=True)
class TrainConfig:
    """Everything that defines a training run.

    Attributes:
        algo: "ac" (the paper's actor-critic) or "cmaes".
        episodes: total episodes (CMA-ES: whole generations, at most this many episodes).
        seed: seed of everything random.
        workers: rollout processes.
        env: the environment.
        com_range, t_range: the RBF grid box [m], [s].
        sigma: exploration noise of the actor-critic [m/s].
        alpha_actor, alpha_critic, beta: actor-critic steps and discount.
        action_bound, alpha_bound: the actor-critic's penalty on a mean beyond the
            task's action bound (see :mod:`.actor_critic`).
        cma_step, cma_popsize, cma_diagonal: CMA-ES initial step [m/s], population, sep-CMA.
        checkpoint_every: episodes between checkpoints.
    """

    algo: str = "ac"
    episodes: int = 2000
    seed: int = 0
    workers: int = 1
    env: EnvSpec = field(default_factory=EnvSpec)
    com_range: tuple[float, float] = (-0.04, 0.04)
    t_range: tuple[float, float] = (0.5, 1.9)   # the decision window of the task
    sigma: float = 0.03
    alpha_actor: float = 0.0005
    alpha_critic: float = 0.2
    beta: float = 0.95
    action_bound: float | None = 0.2   # the task's v_max
    alpha_bound: float = 1.0
    cma_step: float = 0.05
    cma_popsize: int | None = None
    cma_diagonal: bool = True
    checkpoint_every: int = 50

    def __post_init__(self):
        if self.algo not in ALGOS:
            raise TrainError(f"unknown algorithm {self.algo!r}; valid: {', '.join(ALGOS)}")
        if self.episodes < 1 or self.workers < 1:
            raise TrainError(f"episodes and workers must be >= 1, got {self.episodes}, "
                             f"{self.workers}")

    def features(self) -> RbfFeatures:
        (c0, c1), (t0, t1) = self.com_range, self.t_range
        return RbfFeatures(com_range=(c0, c1), t_range=(t0, t1))


@dataclass
class History:
    """Per-episode figures of a run (in episode order)."""

    returns: list[float] = field(default_factory=list)
    momentum: list[float] = field(default_factory=list)
    fell: list[bool] = field(default_factory=list)
    wall_s: float = 0.0   # wall time spent training [s], over all resumes

    def add(self, ep: Episode) -> None:
        self.returns.append(ep.ret)
        self.momentum.append(ep.momentum)
        self.fell.append(ep.fell)

    def __len__(self) -> int:
        return len(self.returns)


def saved_config(run_dir) -> TrainConfig:
    """The configuration stored in a run folder's checkpoint."""
    path = Path(run_dir) / CHECKPOINT
    if not path.is_file():
        raise TrainError(f"nothing to resume: no {CHECKPOINT} in {run_dir}")
    try:
        with open(path, "rb") as fh:
            return pickle.load(fh)["config"]
    except Exception as err:  # a damaged checkpoint: say so instead of a traceback
        raise TrainError(f"{path}: unreadable checkpoint ({type(err).__name__}: {err})") from err


def episode_seed(seed: int, index: int) -> int:
    """A 32-bit seed for episode ``index`` of run ``seed`` (independent streams)."""
    return int(np.random.SeedSequence([seed, index]).generate_state(1)[0])


class Trainer:
    """One training run in ``run_dir``.

    Args:
        config: the run's configuration (ignored in favour of the checkpoint's on resume,
            except ``episodes`` (more extends the run, as many as done just finishes it)
            and ``workers`` (the actor-critic's result depends on the worker count, which
            sets how many episodes share one policy snapshot; CMA-ES's does not).
        run_dir: folder for the checkpoint and pictures.
        resume: continue from ``run_dir/checkpoint.pkl``.
    """

    def __init__(self, config: TrainConfig, run_dir, resume: bool = False):
        self.run_dir = Path(run_dir)
        self.history = History()
        state = None
        if resume:
            path = self.run_dir / CHECKPOINT
            if not path.is_file():
                raise TrainError(f"nothing to resume: no {CHECKPOINT} in {self.run_dir}")
            with open(path, "rb") as fh:
                saved = pickle.load(fh)
            config = replace(saved["config"], episodes=config.episodes, workers=config.workers)
            self.history, state = saved["history"], saved["learner"]
        self.config = config
        self.policy = GaussianPolicy(config.features(), config.sigma)
        self.learner: Any
        if config.algo == "ac":
            self.learner = ActorCritic(self.policy, config.alpha_actor, config.alpha_critic,
                                       config.beta, config.action_bound, config.alpha_bound)
        else:
            self.learner = Cmaes(self.policy, config.cma_step, config.seed, config.cma_popsize,
                                 config.cma_diagonal)
        if state is not None:
            self.learner.load_state(state)

    @property
    def done(self) -> int:
        return len(self.history)

    def _batch(self, pool: Executor) -> None:
        c = self.config
        if c.algo == "ac":
            n = min(c.workers, c.episodes - self.done)
            snap = self.policy.copy()
            jobs = [Job(snap, True, episode_seed(c.seed, self.done + i)) for i in range(n)]
            for ep in pool.run(jobs):
                self.learner.learn_episode(ep.transitions())
                self.history.add(ep)
        else:
            cands = self.learner.ask()
            jobs = []
            for i, params in enumerate(cands):
                p = self.policy.copy()
                p.params = params
                jobs.append(Job(p, False, episode_seed(c.seed, self.done + i)))
            eps = pool.run(jobs)
            self.learner.tell([ep.ret for ep in eps])
            for ep in eps:
                self.history.add(ep)

    @property
    def finished(self) -> bool:
        """Whether the run has done all its batches."""
        return not self._remaining_batches()

    def _remaining_batches(self) -> bool:
        c = self.config
        if c.algo == "ac":
            return self.done < c.episodes
        return self.done + self.learner.popsize <= c.episodes

    def train(self, progress: bool = True, stop_after: int | None = None,
              pool: PoolFactory = local_pool,
              on_batch: Callable[[int], None] | None = None) -> GaussianPolicy:
        """Run until ``episodes`` (or ``stop_after`` more batches); returns the policy.

        ``pool`` makes the executor that runs the episodes (:func:`.rollout.local_pool`
        by default); the result does not depend on it, only on seed and worker count.
        ``on_batch(n)`` is called after each batch with its number of episodes.
        """
        self.run_dir.mkdir(parents=True, exist_ok=True)
        c = self.config
        last_ckpt = self.done
        bar = tqdm(total=c.episodes, initial=self.done, disable=not progress, file=sys.stderr,
                   unit="ep", desc=f"train {c.algo}", dynamic_ncols=True)
        batches = 0
        t0 = time.perf_counter()
        with pool(c.env, c.workers) as executor:
            while self._remaining_batches() and (stop_after is None or batches < stop_after):
                before = self.done
                self._batch(executor)
                batches += 1
                bar.update(self.done - before)
                if on_batch is not None:
                    on_batch(self.done - before)
                recent = slice(max(0, self.done - 50), self.done)
                bar.set_postfix(reward=f"{np.mean(self.history.returns[recent]):.3f}",
                                momentum=f"{np.mean(self.history.momentum[recent]):.4f}",
                                refresh=False)
                if self.done - last_ckpt >= c.checkpoint_every:
                    self.history.wall_s = (getattr(self.history, "wall_s", 0.0)
                                           + time.perf_counter() - t0)
                    t0 = time.perf_counter()
                    self.save_checkpoint()
                    last_ckpt = self.done
        bar.close()
        self.history.wall_s = getattr(self.history, "wall_s", 0.0) + time.perf_counter() - t0
        self.save_checkpoint()
        return self.policy

    def save_checkpoint(self) -> Path:
        """Write config, learner state and history atomically."""
        self.run_dir.mkdir(parents=True, exist_ok=True)
        path = self.run_dir / CHECKPOINT
        tmp = path.with_name(CHECKPOINT + ".tmp")
        with open(tmp, "wb") as fh:
            pickle.dump({"config": self.config, "learner": self.learner.state(),
                         "history": self.history}, fh)
        os.replace(tmp, path)
        return path

    def deterministic_policy(self) -> GaussianPolicy:
        """The learned policy (CMA-ES: the search mean), to be run by its mean."""
        if self.config.algo == "cmaes":
            self.policy.params = self.learner.mean
        return self.policy

    def summary(self) -> dict:
        c = self.config
        return {"config": asdict(c) | {"env": {"kind": c.env.kind, "options": c.env.options}},
                "episodes": self.done}
