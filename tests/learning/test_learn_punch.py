"""End to end on real DART physics: a short CMA-ES run beats the initial policy and exports."""

import numpy as np

from hoapstack.learning.evaluate import evaluate
from hoapstack.learning.export import load_learned
from hoapstack.learning.report import finish
from hoapstack.learning.rollout import EnvSpec
from hoapstack.learning.task import TaskConfig
from hoapstack.learning.train import TrainConfig, Trainer
from hoapstack.wholebody.punch import PunchParams

SHORT = EnvSpec("punch", {"task": TaskConfig(t_start=0.3, t_end=1.2),
                          "punch": PunchParams(t_raise=0.1, raise_duration=0.6, t_a=0.9)})


def test_short_cmaes_run_beats_the_initial_policy_and_exports(tmp_path):
    """12 CMA-ES episodes give a policy that punches harder, exported and reloaded intact."""
    cfg = TrainConfig(algo="cmaes", episodes=12, seed=0, env=SHORT, t_range=(0.3, 1.2),
                      cma_popsize=6, cma_step=0.05)
    tr = Trainer(cfg, tmp_path / "run")
    policy = tr.train(progress=False)
    assert tr.done == 12 and max(tr.history.momentum) > 0
    out = tmp_path / "learned.npz"
    summary = finish(out, tmp_path / "run", tr.deterministic_policy(), SHORT,
                     [tr.history.returns], [tr.history.momentum], {"algo": "cmaes"},
                     starts=(0.0, 0.01))
    assert summary["momentum_learned"] > 1.2 * summary["momentum_initial"] > 0
    assert not summary["fell_learned"]
    learned = load_learned(out)
    np.testing.assert_array_equal(learned.theta, policy.theta)
    n = len(learned.nominal_t)
    assert learned.nominal_q.shape == learned.nominal_q_target.shape == (n, 21)
    assert abs(n * 0.001 - 1.2) < 0.002
    # the targets lead the measured angles by the servo lag, within a few hundredths of a rad
    assert np.abs(learned.nominal_q_target - learned.nominal_q).max() < 0.05
    assert learned.task["t_b"] > 0.9
    for png in ("learning_curve", "momentum_curve", "policy", "com_trajectories"):
        assert (tmp_path / "run" / f"{png}.png").stat().st_size > 5000
    ev = evaluate(learned.policy(), SHORT, runs=1, spread=0.0).as_dict()
    assert ev["momentum_learned"] == summary["momentum_learned"]
    assert ev["momentum_initial"] == summary["momentum_initial"]
