"""A stronger comparator: CMA-ES over the same policy parameters, episodic.

Each candidate is a parameter vector of the :class:`GaussianPolicy`; its fitness
is the return of one episode run with the policy's deterministic mode (the mean,
no action noise), so CMA-ES explores in parameter space instead of action space.
The ``cma`` package (Hansen) minimises, so it is told minus the returns.

Seeding: ``cma`` draws from numpy's global generator; its option ``seed`` seeds
that generator (0 would mean "from the clock", hence seed + 1). A checkpoint
keeps the generator's state with the strategy so a resumed run draws the same
candidates as an uninterrupted one.
"""

from __future__ import annotations

import pickle
import warnings

import numpy as np

from hoapstack.learning.learners.actor_critic import LearnerError
from hoapstack.learning.policy import GaussianPolicy


class Cmaes:
    """ask / tell CMA-ES over ``policy.params``.

    Args:
        policy: the policy; its current params are the initial mean.
        step: initial step size in parameter units [m/s].
        seed: seed of the search.
        popsize: candidates per generation (default: cma's 4 + 3 ln n).
        diagonal: learn a diagonal covariance (sep-CMA), faster in 100 dimensions
            when the budget is a few hundred episodes.
    """

    def __init__(self, policy: GaussianPolicy, step: float = 0.03, seed: int = 0,
                 popsize: int | None = None, diagonal: bool = True):
        if not step > 0:
            raise LearnerError(f"step must be > 0, got {step}")
        self.policy = policy
        opts = {"seed": int(seed) + 1, "verbose": -9, "CMA_diagonal": bool(diagonal)}
        if popsize is not None:
            opts["popsize"] = int(popsize)
        import cma  # here, not at the top: it imports scipy.stats (0.8 s), and every CLI call
        #             would pay that when the parser imports the train command

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.es = cma.CMAEvolutionStrategy(policy.params, step, opts)
        self._pending: list[np.ndarray] = []

    @property
    def popsize(self) -> int:
        return int(self.es.popsize)

    def ask(self) -> list[np.ndarray]:
        """The next generation's candidate parameter vectors."""
        if not self._pending:
            self._pending = [np.asarray(c, dtype=float) for c in self.es.ask()]
        return [c.copy() for c in self._pending]

    def tell(self, returns) -> None:
        """Report the returns of the candidates from :meth:`ask`, in the same order."""
        returns = np.asarray(returns, dtype=float)
        if returns.shape != (len(self._pending),):
            raise LearnerError(f"expected {len(self._pending)} returns, got {returns.shape}")
        self.es.tell(self._pending, list(-returns))
        self._pending = []
        self.policy.params = self.mean

    @property
    def mean(self) -> np.ndarray:
        """The search distribution's mean: the current best guess of the parameters."""
        return np.asarray(self.es.mean, dtype=float).copy()

    def state(self) -> bytes:
        """Pickled strategy + numpy's global generator (a checkpoint of our own, trusted)."""
        return pickle.dumps({"es": self.es, "pending": self._pending,
                             "np_random": np.random.get_state()})

    def load_state(self, blob: bytes) -> None:
        data = pickle.loads(blob)
        self.es, self._pending = data["es"], data["pending"]
        np.random.set_state(data["np_random"])
        self.policy.params = self.mean
