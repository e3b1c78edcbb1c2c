"""Tests of the TD critic, the actor-critic and the CMA-ES comparator on toy problems."""

import numpy as np
import pytest

from hoapstack.learning.features import RbfFeatures
from hoapstack.learning.learners.actor_critic import ActorCritic, LearnerError, TdCritic, Transition
from hoapstack.learning.learners.cmaes import Cmaes
from hoapstack.learning.policy import GaussianPolicy

TOY = RbfFeatures(com_range=(-0.04, 0.04), t_range=(0.0, 1.0))


def _one_hot(n):
    eye = np.eye(n)
    return lambda s: eye[int(s)]


def test_td_critic_converges_to_the_analytic_value_on_a_chain():
    """TD(0) on a 5-state random walk reaches V = (I - beta P)^-1 r within 0.02."""
    n, beta = 5, 0.9
    P = np.zeros((n, n))
    r = np.zeros(n)
    for s in range(n):
        for s2 in (s - 1, s + 1):
            if 0 <= s2 < n:
                P[s, s2] = 0.5
        r[s] = 0.5 if s == n - 1 else 0.0   # stepping off the right end pays 1
    v_true = np.linalg.solve(np.eye(n) - beta * P, r)
    critic = TdCritic(_one_hot(n), n, alpha=0.02, beta=beta)
    rng = np.random.default_rng(0)
    for episode in range(4000):
        if episode == 3000:
            critic.alpha = 0.004   # smaller steps at the end to average the noise out
        s = 2
        while True:
            s2 = s + (1 if rng.random() < 0.5 else -1)
            done = s2 < 0 or s2 >= n
            critic.update(s, 1.0 if s2 >= n else 0.0, None if done else s2, done)
            if done:
                break
            s = s2
    np.testing.assert_allclose(critic.w, v_true, atol=0.02)


def _toy_episode(policy, rng, explore=True):
    """Drive a point from 0 to 0.03 m in 1 s by velocity commands; paid at the end."""
    p, out = 0.0, []
    for k in range(20):
        x = np.array([p, k * 0.05])
        a = policy.sample(x, rng) if explore else policy.mean(x)
        p += float(np.clip(a, -0.1, 0.1)) * 0.05
        last = k == 19
        out.append(Transition(x, a, -1000 * (p - 0.03) ** 2 if last else 0.0,
                              np.array([p, (k + 1) * 0.05]), last))
    return out


def _ret(policy, rng):
    return sum(t.c for t in _toy_episode(policy, rng, explore=False))


def test_actor_critic_improves_on_a_toy_task():
    """200 episodes of actor-critic cut the toy task's deterministic cost at least tenfold."""
    pol = GaussianPolicy(TOY, sigma=0.02)
    agent = ActorCritic(pol, alpha_actor=0.001, alpha_critic=0.2, beta=0.95)
    rng = np.random.default_rng(0)
    before = _ret(pol, rng)
    for _ in range(200):
        agent.learn_episode(_toy_episode(pol, rng))
    after = _ret(pol, rng)
    assert before == pytest.approx(-0.9)
    assert after > 0.1 * before


def test_actor_critic_state_round_trip_continues_identically():
    """Saving and loading the learner's state gives the same continuation."""
    def run(split):
        pol = GaussianPolicy(TOY, sigma=0.02)
        agent = ActorCritic(pol, alpha_actor=0.001)
        for i in range(10):
            if i == split:
                state = agent.state()
                pol = GaussianPolicy(TOY, sigma=0.02)
                agent = ActorCritic(pol, alpha_actor=0.001)
                agent.load_state(state)
            agent.learn_episode(_toy_episode(pol, np.random.default_rng(i)))
        return pol.params
    np.testing.assert_array_equal(run(None), run(4))


def test_bad_learner_parameters_are_rejected():
    """beta outside [0, 1) and non-positive steps raise LearnerError."""
    with pytest.raises(LearnerError, match="beta"):
        ActorCritic(GaussianPolicy(TOY), beta=1.0)
    with pytest.raises(LearnerError, match="alpha_actor"):
        ActorCritic(GaussianPolicy(TOY), alpha_actor=0.0)


def test_cmaes_improves_and_resumes_identically():
    """CMA-ES solves the toy task in 10 generations; a resumed search draws the same candidates."""
    rng = np.random.default_rng(0)

    def generation(es, pol):
        cands = es.ask()
        returns = []
        for c in cands:
            pol.params = c
            returns.append(_ret(pol, rng))
        es.tell(returns)

    pol = GaussianPolicy(TOY)
    es = Cmaes(pol, step=0.03, seed=3)
    for _ in range(5):
        generation(es, pol)
    blob = es.state()
    for _ in range(5):
        generation(es, pol)
    pol.params = es.mean
    assert _ret(pol, rng) > 0.01 * -0.9
    pol2 = GaussianPolicy(TOY)
    es2 = Cmaes(pol2, step=0.03, seed=99)
    es2.load_state(blob)
    for _ in range(5):
        generation(es2, pol2)
    np.testing.assert_array_equal(es2.mean, es.mean)


def test_bound_penalty_pulls_a_runaway_mean_back_inside_the_action_range():
    """With zero TD error, a mean beyond the action bound is pulled back to within it."""
    pol = GaussianPolicy(TOY, sigma=0.02, theta=np.full(100, 0.8))
    agent = ActorCritic(pol, alpha_actor=1e-9, alpha_critic=1e-9, action_bound=0.2,
                        alpha_bound=1.0)
    x = np.array([0.0, 0.5])
    for _ in range(300):
        agent.update(Transition(x, 0.8, 0.0, x, True))
    assert 0.19 < pol.mean(x) < 0.21
    free = ActorCritic(GaussianPolicy(TOY, theta=np.full(100, 0.8)), alpha_actor=1e-9)
    free.update(Transition(x, 0.8, 0.0, x, True))
    assert free.policy.mean(x) > 0.79
