"""The paper's learner: policy-gradient actor-critic (Kimura & Kobayashi 1998; Matsubara
et al. 2008, sec. 4).

Critic, linear in the same kind of features, trained by TD(0):

.. math::

    \\delta_t = c_t + \\beta V(x_{t+1}) - V(x_t), \\qquad
    V(x) = w^T \\phi(x), \\qquad w \\leftarrow w + \\alpha_w \\delta_t \\phi(x_t)

Actor, with an eligibility trace of the score function:

.. math::

    D_t = \\beta D_{t-1} + \\nabla_\\theta \\log\\pi(a_t \\mid x_t), \\qquad
    \\theta \\leftarrow \\theta + \\alpha_\\theta D_t \\delta_t, \\qquad 0 \\le \\beta < 1

Action bound (not in the paper, needed because the environment clips the action
to |a| <= a_max): where the mean leaves the bound, every sample is clipped to the
same action, the outcome no longer depends on the sample and the score-function
gradient carries no information, so the mean would drift off unchecked (it did:
after the punch it ran to 0.8 m/s and the robot fell every episode). A penalty
pulls it back, on each step with |mu(x_t)| > a_max:

.. math::

    \\theta \\leftarrow \\theta - \\alpha_b\\,(\\mu(x_t) - \\mathrm{clip}(\\mu(x_t)))\\,\\phi(x_t)

The trace restarts at zero each episode. The last transition of an episode has
V(x_T) = 0: time is part of the state and the episode ends at a fixed time (or
on a fall), so the episode end is a true terminal state of this finite task.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from hoapstack.exceptions import HoapError
from hoapstack.learning.policy import GaussianPolicy


class LearnerError(HoapError):
    """Bad learner parameters or state."""


@dataclass(frozen=True, slots=True)
class Transition:
    """One decision: state x (2,), action a [m/s], reward c, next state, and whether it ended."""

    x: np.ndarray
    a: float
    c: float
    x_next: np.ndarray
    terminal: bool


class TdCritic:
    """V(x) = w^T phi(x), learned by TD(0) with discount beta and step alpha."""

    def __init__(self, features: Callable[[np.ndarray], np.ndarray], n: int, alpha: float,
                 beta: float):
        if not 0.0 <= beta < 1.0:
            raise LearnerError(f"beta must satisfy 0 <= beta < 1, got {beta}")
        if not alpha > 0:
            raise LearnerError(f"alpha must be > 0, got {alpha}")
        self.features, self.alpha, self.beta = features, alpha, beta
        self.w = np.zeros(n)

    def value(self, x) -> float:
        return float(self.features(x) @ self.w)

    def update(self, x, c: float, x_next, terminal: bool) -> float:
        """One TD(0) step; returns delta = c + beta V(x') - V(x) (computed before the step)."""
        phi = self.features(x)
        v_next = 0.0 if terminal else self.value(x_next)
        delta = c + self.beta * v_next - float(phi @ self.w)
        self.w += self.alpha * delta * phi
        return delta


class ActorCritic:
    """Policy-gradient actor-critic with an eligibility trace, as in the paper.

    Args:
        policy: the Gaussian policy whose ``params`` are learned.
        alpha_actor: actor step alpha_theta.
        alpha_critic: critic step alpha_w.
        beta: discount and trace decay, 0 <= beta < 1.
        action_bound: a_max [m/s] of the bound penalty (None: no penalty).
        alpha_bound: its step alpha_b.
    """

    def __init__(self, policy: GaussianPolicy, alpha_actor: float = 0.5,
                 alpha_critic: float = 0.2, beta: float = 0.95,
                 action_bound: float | None = None, alpha_bound: float = 1.0):
        if not alpha_actor > 0:
            raise LearnerError(f"alpha_actor must be > 0, got {alpha_actor}")
        self.policy, self.alpha_actor = policy, alpha_actor
        self.action_bound, self.alpha_bound = action_bound, alpha_bound
        self.critic = TdCritic(policy.features, policy.features.size, alpha_critic, beta)
        self.trace = np.zeros(policy.n_params)

    @property
    def beta(self) -> float:
        return self.critic.beta

    def begin_episode(self) -> None:
        """Clear the eligibility trace D."""
        self.trace[:] = 0.0

    def act(self, x, rng: np.random.Generator) -> float:
        """Sample an exploratory action a ~ pi(. | x) [m/s]."""
        return self.policy.sample(x, rng)

    def update(self, t: Transition) -> float:
        """One step of critic and actor; returns the TD error delta."""
        delta = self.critic.update(t.x, t.c, t.x_next, t.terminal)
        self.trace *= self.beta
        self.trace += self.policy.grad_log_prob(t.x, t.a)
        step = self.alpha_actor * delta * self.trace
        if self.action_bound is not None:
            phi = self.policy.features(t.x)
            mu = float(phi @ self.policy.theta)
            excess = mu - min(max(mu, -self.action_bound), self.action_bound)
            if excess:
                step[: phi.size] -= self.alpha_bound * excess * phi
        self.policy.params = self.policy.params + step
        return delta

    def learn_episode(self, transitions: Iterable[Transition]) -> float:
        """Apply a whole episode's transitions in order; returns its return sum c_t.

        Used when episodes are rolled out in worker processes with the policy as it
        was when the episode started (the paper updates online; with one worker and
        per-step updates in the loop the two are the same up to the policy used to
        sample within one episode).
        """
        self.begin_episode()
        total = 0.0
        for t in transitions:
            self.update(t)
            total += t.c
        return total

    def state(self) -> dict[str, np.ndarray]:
        """Everything needed to resume learning (arrays only)."""
        return {"params": self.policy.params, "w": self.critic.w.copy(),
                "trace": self.trace.copy()}

    def load_state(self, state: dict[str, np.ndarray]) -> None:
        self.policy.params = state["params"]
        self.critic.w = np.array(state["w"], dtype=float)
        self.trace = np.array(state["trace"], dtype=float)
