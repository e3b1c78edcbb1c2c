"""The `paper` task preset: its reading of the paper's stroke on this model, its window, and
the still robot's punch on DART (the ball at 80 % of the stroke, placed from the still stance)."""

import math
from dataclasses import replace

import numpy as np
import pytest

from hoapstack.cli import build_parser, main
from hoapstack.cluster.sweep import Sweep
from hoapstack.commands.train import _configs
from hoapstack.learning.presets import PAPER_PUNCH, TASKS
from hoapstack.learning.task import PunchEnv, TaskConfig, TaskError, punch_spec
from hoapstack.wholebody.punch import PunchParams
from hoapstack.wholebody.stance import StanceError, still_stance

PAPER_P, PAPER_Q, PAPER_F = 0.03, 0.21, 1.5   # the paper's stroke [m], [m], [Hz]


def test_the_paper_preset_decides_and_spans_its_rbf_grid_over_0_5_to_4_s(tmp_path):
    """The decision window and the RBF grid of `train --task paper` and of a sweep's paper
    point are the paper's (0.5, 4.0) s; the default task keeps its (0.5, 1.9) s."""
    assert (TASKS["paper"].t_start, TASKS["paper"].t_end) == (0.5, 4.0)
    args = build_parser().parse_args(["train", "--task", "paper", "--out",
                                      str(tmp_path / "l.npz"), "--workers", "1"])
    (config, _, _), = _configs(args, tmp_path / "run")
    task = config.env.options["task"]
    assert (task.t_start, task.t_end) == (0.5, 4.0)
    assert config.features().t_range == (0.5, 4.0)
    assert config.features().axes[1][[0, -1]].tolist() == [0.5, 4.0]
    assert config.env.options["punch"] == PunchParams(**PAPER_PUNCH)
    sweep = Sweep.make({"tasks": "default,paper", "seeds": [0]})
    default, paper = (sweep.config(p) for p in sweep.points())
    assert paper.t_range == (0.5, 4.0) and paper.env.options["task"].t_end == 4.0
    assert default.t_range == (0.5, 1.9) and "punch" not in default.env.options
    args = build_parser().parse_args(["train", "--out", str(tmp_path / "d.npz")])
    (config, _, _), = _configs(args, tmp_path / "run2")
    assert config.t_range == (0.5, 1.9) and config.env.options["task"].t_end == 1.9


def test_train_with_an_unknown_task_is_a_one_line_usage_error(capsys):
    assert main(["train", "--task", "bad-name"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "bad-name" in err and "paper" in err, err
    with pytest.raises(TaskError, match="unknown task preset 'bad-name'"):
        punch_spec(task="bad-name")


def test_the_papers_stroke_cannot_stand_in_the_torso_frame_but_fits_between_the_feet(
        model, crouched):
    """q + p = 0.24 m is beyond the fist's reach in the torso (waist) frame; the pelvis frame
    is the same frame at the start; measured from the ground between the feet, the preset's
    target is the paper's q = 0.21 m and its peak is inside the reach."""
    q_stretched = np.zeros(21)  # the arms straight forward, horizontal
    reach = model.frame_position("r_fist", q_stretched)[0]
    assert PAPER_Q <= reach < PAPER_Q + PAPER_P        # q itself is a straight arm
    pelvis = model.frame_placement("pelvis", crouched)
    assert np.allclose(pelvis.homogeneous, np.eye(4))  # pelvis frame == torso frame
    P = PunchParams(**PAPER_PUNCH)
    assert (P.p, P.frequency) == (PAPER_P, PAPER_F)
    base = model.standing_base(crouched)             # world: the soles' midpoint, x = 0
    target = base.rotation @ np.array(P.pre_punch) + base.translation
    assert target[0] == pytest.approx(PAPER_Q, abs=5e-4)
    shoulder = model.frame_position("r_shoulder_pitch_link", crouched)
    arm = np.linalg.norm(model.frame_position("r_fist", q_stretched) - shoulder)
    side = np.array(P.pre_punch[1:]) - shoulder[1:]
    reach_there = shoulder[0] + math.sqrt(arm ** 2 - side @ side)
    assert P.q + P.p < reach_there - 0.004            # the peak 4 mm or more inside
    # the last two snapshots of the paper's Fig. 7 (2.16 s, 2.33 s): the out-stroke
    assert P.t_a == 2.16 and P.t_a + 0.25 / P.frequency == pytest.approx(2.33, abs=0.005)


def test_the_still_stance_holds_the_com_and_moves_the_torso_back(model, crouched):
    """With the fist at the paper's contact point and the CoM held over the feet, the torso
    retreats by more than the 20 % of the stroke left after the contact point: a ball placed
    from the crouched start would be out of the still robot's reach."""
    P = PunchParams(**PAPER_PUNCH)
    contact = np.array([P.contact_x(0.8), P.pre_punch[1], P.pre_punch[2]])
    q = still_stance(model, crouched, contact)
    assert np.abs(model.frame_position("r_fist", q) - contact).max() < 1e-5
    start, stance = model.standing_base(crouched), model.standing_base(q)
    c0 = model.com(crouched, start)
    c1 = model.com(q, stance)                        # both: the soles' midpoint at x = y = 0
    assert np.abs(c1[:2] - c0[:2]).max() < 1e-5
    retreat = start.translation[0] - stance.translation[0]
    assert retreat > 0.2 * P.p
    with pytest.raises(StanceError, match="cannot settle"):
        still_stance(model, crouched, np.array([0.26, -0.10, 0.06]), max_steps=300)


class _Contact(PunchEnv):
    """Records the tick of the first fist-ball contact."""

    first_contact: int | None = None

    def after_tick(self):
        if self.first_contact is None and self.ball.touching:
            self.first_contact = self.ticks


def _still(env):
    obs, _ = env.reset(seed=0, options={"com_offset": 0.0, "record": True})
    while True:
        obs, _, term, trunc, info = env.step(np.array([0.0]))
        if term or trunc:
            return obs, term, trunc, info


def test_the_still_robots_paper_punch_meets_the_ball_at_80_percent_and_stays_up(model,
                                                                                crouched):
    """DART, the whole 4 s episode with the CoM held: no fall, the fist meets the ball near
    the planned t_b at 80 % of the stroke, the torso where the still stance put it."""
    env = _Contact(**punch_spec("dart", task="paper").options)
    obs, term, trunc, info = _still(env)
    assert trunc and not term and not info["fell"] and obs[1] == pytest.approx(4.0)
    assert info["momentum"] > 0.01
    t_contact = env.first_contact * 1e-3
    assert env.t_b == pytest.approx(2.16 + math.asin(0.8) / (2 * math.pi * 1.5))
    assert abs(t_contact - env.t_b) < 0.02
    q = info["trace"]["q"][env.first_contact - 1]
    P = env.punch
    assert model.frame_position("r_fist", q)[0] == pytest.approx(P.contact_x(0.8), abs=1e-3)
    predicted = model.standing_base(still_stance(
        model, crouched, np.array([P.contact_x(0.8), P.pre_punch[1], P.pre_punch[2]])))
    torso = model.standing_base(q).translation
    assert np.abs(torso[:2] - predicted.translation[:2]).max() < 1e-3
    env.close()


def test_placed_from_the_crouched_start_the_ball_is_beyond_the_still_robots_reach():
    """The same stroke with the ball placed as the default task places it: no contact."""
    options = punch_spec("dart", task="paper").options
    options["task"] = replace(options["task"], ball_stance="crouched", t_end=2.6)
    env = PunchEnv(**options)
    _, term, _, info = _still(env)
    assert not term and info["momentum"] == 0.0
    env.close()


def test_a_checkpoint_from_before_ball_stance_resumes_with_the_crouched_ball():
    """A pickled TaskConfig without the later field unpickles with its default."""
    state = TaskConfig(t_end=1.7, init_spread=0.01).__getstate__()
    old = TaskConfig.__new__(TaskConfig)
    old.__setstate__(state[:-1])
    assert old == TaskConfig(t_end=1.7, init_spread=0.01) and old.ball_stance == "crouched"
    with pytest.raises(TaskError, match="ball_stance must be one of crouched, contact"):
        TaskConfig(ball_stance="standing")
