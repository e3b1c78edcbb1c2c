"""--zmp-feedback BETA: the task's controller's share of measured-ZMP feedback (beta = 1: the
paper's pure measured-ZMP law), on DART, in learned.npz, in eval and in sweeps; bad values."""

import numpy as np
import pytest

from hoapstack.cli import main
from hoapstack.cluster.sweep import Settings, Sweep, SweepError
from hoapstack.constants import REFERENCE_PHYSICS_DT
from hoapstack.learning import export as ex
from hoapstack.learning.evaluate import learned_task
from hoapstack.learning.features import RbfFeatures
from hoapstack.learning.policy import GaussianPolicy
from hoapstack.learning.task import PunchEnv, TaskError, punch_spec
from hoapstack.wholebody.controller import ControllerConfig


class _ZmpTrace(PunchEnv):
    """Records the measured and the objective ZMP of every tick."""

    def after_tick(self):
        s = self.controller.state
        self.trace.append(np.r_[s.zmp, s.zmp_objective])


def _still_zmp(zmp_feedback):
    # the controller's law on the reference simulation (the training step rocks out of the
    # short task's stance sooner at beta = 1: the pure law is the unstable case)
    spec = punch_spec("dart", {"physics_dt": REFERENCE_PHYSICS_DT}, task="short",
                      zmp_feedback=zmp_feedback)
    env = _ZmpTrace(**spec.options)
    env.trace = []
    env.reset(seed=0, options={"com_offset": 0.0})
    while True:
        *_, term, trunc, info = env.step(np.array([0.0]))
        if term or trunc:
            env.close()
            return np.array(env.trace), info


def test_the_pure_measured_zmp_law_changes_the_compensation_on_dart():
    """Under the still robot's punch, beta = 0.25 given is the default bit for bit; beta = 1
    feeds the measured ZMP back at full gain and excites the servos' rocking mode
    (zmp_compensation's docstring): the ZMP swings far wider around the objective."""
    default, info0 = _still_zmp(None)
    given, _ = _still_zmp(0.25)
    pure, info1 = _still_zmp(1.0)
    assert np.array_equal(default, given)
    assert not info0["fell"] and info0["momentum"] > 0
    assert info1["task"]["controller"] == {"zmp_feedback": 1.0, "zmp_gain": 0.05}
    assert np.abs(pure[:, :2] - default[:, :2]).max() > 0.005

    def rms_error(trace):
        return float(np.sqrt(np.mean(np.sum((trace[:, :2] - trace[:, 2:]) ** 2, axis=1))))

    assert rms_error(pure) > 3 * rms_error(default)


def _learned_file(path, task: dict):
    pol = GaussianPolicy(RbfFeatures(t_range=(0.3, 1.2)), sigma=0.03)
    n = 5
    return ex.save_learned(path, pol, nominal_t=np.arange(n) * 0.001,
                           nominal_com=np.zeros((n, 3)), nominal_q=np.zeros((n, 21)),
                           nominal_q_target=np.zeros((n, 21)),
                           joint_names=[f"j{i}" for i in range(21)], task=task,
                           meta={"algo": "ac", "seed": 0})


def test_learned_npz_keeps_beta_and_eval_uses_it_unless_told(tmp_path):
    """The task parameters hold beta; eval rebuilds the controller with the file's beta, or
    with the one given; a file from before beta was stored runs the default controller."""
    task = PunchEnv(**punch_spec("dart", task="short", zmp_feedback=1.0).options).task_dict()
    path = _learned_file(tmp_path / "pure.npz", task)
    _, spec = learned_task(path)
    assert spec.options["controller"].zmp_feedback == 1.0
    _, spec = learned_task(path, zmp_feedback=0.5)
    assert spec.options["controller"].zmp_feedback == 0.5
    old = {k: v for k, v in task.items() if k != "controller"}
    _, spec = learned_task(_learned_file(tmp_path / "old.npz", old))
    assert "controller" not in spec.options
    default = ControllerConfig().zmp_feedback
    assert PunchEnv(**spec.options).controller_config.zmp_feedback == default
    with pytest.raises(TaskError, match="zmp_feedback"):
        learned_task(path, zmp_feedback=1.5)


@pytest.mark.parametrize("bad", ["1.5", "-0.1", "nan", "x"])
def test_a_bad_beta_is_a_one_line_usage_error(bad, tmp_path, capsys):
    for argv in (["train", "--zmp-feedback", bad],
                 ["eval", "--policy", str(tmp_path / "l.npz"), "--zmp-feedback", bad],
                 ["sweep", "--seeds", "0", "--zmp-feedback", bad, "--out", str(tmp_path)]):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and "--zmp-feedback" in err and bad in err, err


@pytest.mark.parametrize("bad", [1.5, -0.1, float("nan"), "1", True])
def test_a_bad_beta_is_refused_by_the_task_and_the_sweep(bad):
    with pytest.raises(TaskError, match="zmp_feedback"):
        punch_spec(zmp_feedback=bad)
    with pytest.raises(SweepError, match="zmp_feedback"):
        Settings(zmp_feedback=bad)


def test_the_sweep_setting_reaches_every_points_controller(tmp_path, capsys):
    """A sweep's zmp_feedback (file or flag) is each point's controller's beta; left unset,
    the sweep and its points are what they were before the setting existed."""
    from hoapstack.cli import build_parser
    from hoapstack.commands.sweep import make_sweep

    path = tmp_path / "s.toml"
    path.write_text('[axes]\nseeds = [0, 1]\n[settings]\nzmp_feedback = 1.0\n')
    sweep, _ = make_sweep(build_parser().parse_args(["sweep", str(path)]))
    assert all(sweep.config(p).env.options["controller"].zmp_feedback == 1.0
               for p in sweep.points())
    assert sweep.as_dict()["settings"]["zmp_feedback"] == 1.0
    sweep, _ = make_sweep(build_parser().parse_args(["sweep", str(path),
                                                     "--zmp-feedback", "0.5"]))
    assert sweep.settings.zmp_feedback == 0.5
    plain = Sweep.make({"seeds": [0]})
    assert "zmp_feedback" not in plain.as_dict()["settings"]
    assert "controller" not in plain.config(plain.points()[0]).env.options
    path.write_text('[axes]\nseeds = [0]\n[settings]\nzmp_feedback = 1.5\n')
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "zmp_feedback must be a number in [0, 1]" in err
    assert not (tmp_path / "out").exists()


def test_the_paper_preset_trains_with_its_law_and_its_files_keep_the_gain(tmp_path):
    """The paper task's controller is the measured-ZMP law of docs/paper_pilot.md (beta and
    k from the preset) in `train`, a sweep and its learned file, which eval rebuilds; the
    default task's controller is untouched; a file from before k was stored runs k 0.05."""
    from hoapstack.learning.presets import TASKS

    law = TASKS["paper"].controller
    spec = punch_spec("dart", task="paper")
    c = spec.options["controller"]
    assert (c.zmp_feedback, c.zmp_gain) == (law["zmp_feedback"], law["zmp_gain"])
    assert "controller" not in punch_spec("dart").options
    assert punch_spec("dart", task="paper", zmp_feedback=0.5).options["controller"].zmp_gain \
        == law["zmp_gain"]
    sweep = Sweep.make({"tasks": "paper", "seeds": [0]})
    assert sweep.config(sweep.points()[0]).env.options["controller"] == c
    task = PunchEnv(**spec.options).task_dict()
    assert task["controller"] == law
    _, again = learned_task(_learned_file(tmp_path / "paper.npz", task))
    assert again.options["controller"] == c
    old = task | {"controller": {"zmp_feedback": 1.0}}
    _, spec = learned_task(_learned_file(tmp_path / "old.npz", old))
    assert spec.options["controller"].zmp_gain == ControllerConfig().zmp_gain == 0.05
