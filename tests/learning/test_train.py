"""Tests of the training machinery on the point-mass stand-in: learning, resume, crash restart."""

import numpy as np

from hoapstack.learning.rollout import EnvSpec, Job, RolloutPool
from hoapstack.learning.train import TrainConfig, Trainer

TOY = dict(env=EnvSpec("pointmass"), com_range=(-0.04, 0.04), t_range=(0.0, 1.0),
           alpha_actor=0.001, checkpoint_every=10)


def _det_return(policy):
    with RolloutPool(EnvSpec("pointmass")) as pool:
        return pool.run([Job(policy, False, 0)])[0].ret


def test_short_actor_critic_run_improves_on_the_initial_policy(tmp_path):
    """200 actor-critic episodes leave the deterministic policy far better than CoM held still."""
    tr = Trainer(TrainConfig(algo="ac", episodes=200, **TOY), tmp_path)
    before = _det_return(tr.policy)
    after = _det_return(tr.train(progress=False))
    assert before < -0.8 and after > 0.1 * before


def test_short_cmaes_run_improves_on_the_initial_policy(tmp_path):
    """10 CMA-ES generations leave the search mean far better than CoM held still."""
    tr = Trainer(TrainConfig(algo="cmaes", episodes=170, **TOY), tmp_path)
    tr.train(progress=False)
    assert tr.done == 170
    assert _det_return(tr.deterministic_policy()) > 0.05 * -0.9


def test_resume_gives_the_same_result_as_an_uninterrupted_run(tmp_path):
    """Stopping and resuming from the checkpoint reproduces the uninterrupted run exactly."""
    for algo, total, part in (("ac", 40, 20), ("cmaes", 68, 34)):
        full = Trainer(TrainConfig(algo=algo, episodes=total, seed=5, **TOY), tmp_path / "a")
        full.train(progress=False)
        first = Trainer(TrainConfig(algo=algo, episodes=part, seed=5, **TOY), tmp_path / "b")
        first.train(progress=False)
        del first
        again = Trainer(TrainConfig(algo=algo, episodes=total, seed=5, **TOY), tmp_path / "b",
                        resume=True)
        again.train(progress=False)
        np.testing.assert_array_equal(again.deterministic_policy().params,
                                      full.deterministic_policy().params)
        assert again.history.returns == full.history.returns
        for d in ("a", "b"):
            (tmp_path / d / "checkpoint.pkl").unlink()


def test_a_crashed_worker_is_restarted_and_its_episode_rerun(tmp_path):
    """A worker that dies mid-batch is replaced; every episode still returns, in order."""
    marker = tmp_path / "crashed"
    spec = EnvSpec("pointmass", {"crash_marker": str(marker)})
    from hoapstack.learning.features import RbfFeatures
    from hoapstack.learning.policy import GaussianPolicy
    pol = GaussianPolicy(RbfFeatures(t_range=(0.0, 1.0)), 0.02)
    jobs = [Job(pol, True, s) for s in range(4)]
    with RolloutPool(spec, workers=2) as pool:
        got = pool.run(jobs)
        assert marker.exists() and pool.restarts >= 1
    with RolloutPool(EnvSpec("pointmass")) as ref:
        want = ref.run(jobs)
    assert [e.ret for e in got] == [e.ret for e in want]


def test_an_episode_that_always_crashes_counts_as_failed_not_fatal():
    """A job that kills every worker it runs on becomes a failed episode; the others finish."""
    from hoapstack.learning.features import RbfFeatures
    from hoapstack.learning.policy import GaussianPolicy
    pol = GaussianPolicy(RbfFeatures(t_range=(0.0, 1.0)), 0.02)
    spec = EnvSpec("pointmass", {"crash_at": 0.5})
    jobs = [Job(pol, False, 0, {"com_offset": 0.0}), Job(pol, False, 1, {"com_offset": 0.5})]
    with RolloutPool(spec, workers=2, max_restarts=1) as pool:
        got = pool.run(jobs)
        assert pool.failed == 1
    assert got[0].momentum > 0 and not got[0].fell
    assert got[1].fell and got[1].ret == -5.0 and len(got[1].a) == 0
