"""Tests of the punching environment on real DART physics (a shortened punch schedule)."""

import math

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from hoapstack.hal.dart.plant_errors import PerturbationError
from hoapstack.learning.task import PunchEnv, TaskConfig
from hoapstack.wholebody.punch import PunchParams
from hoapstack.wholebody.references import PSI_DIR

# the punch 1.2 s earlier than the default so that an episode takes 1.2 s of simulated time
SHORT_PUNCH = PunchParams(t_raise=0.1, raise_duration=0.6, t_a=0.9)
SHORT_TASK = TaskConfig(t_start=0.3, t_end=1.2)


def short_env(**kw):
    return PunchEnv(task=SHORT_TASK, punch=SHORT_PUNCH, **kw)


def _episode(env, policy, seed=0, options=None):
    obs, _ = env.reset(seed=seed, options=options)
    ret, steps, obs_list = 0.0, 0, [obs]
    while True:
        obs, r, term, trunc, info = env.step(np.array([policy(obs)]))
        ret += r
        steps += 1
        obs_list.append(obs)
        if term or trunc:
            return ret, term, trunc, info, np.array(obs_list)


def test_env_passes_the_gymnasium_checker():
    """gymnasium's env_checker accepts the environment (spaces, seeding, step API)."""
    env = short_env()
    check_env(env, skip_render_check=True)
    env.close()


def test_com_held_still_lands_the_punch_and_is_deterministic():
    """With the CoM held the fist strikes the ball near t_b, nothing falls, runs are identical."""
    env = short_env()
    ret, term, trunc, info, obs = _episode(env, lambda o: 0.0)
    assert trunc and not term and not info["fell"]
    np.testing.assert_allclose(np.diff(obs[:, 1]), 0.05, atol=1e-9)
    assert obs[0, 1] == pytest.approx(0.3) and obs[-1, 1] == pytest.approx(1.2)
    assert 0.01 < info["momentum"] < 0.2          # 0.1 kg ball at 0.1-2 m/s
    # struck inside the window: the return is k * (max horizontal speed)^2
    assert ret == pytest.approx(SHORT_TASK.reward_scale * info["ball_speed"] ** 2, rel=1e-9)
    again = _episode(env, lambda o: 0.0)
    assert again[0] == ret and again[3]["momentum"] == info["momentum"]
    env.close()


def test_action_moves_the_com_along_psi():
    """a = 0.05 m/s for 0.3 s moves the CoM about a t (sin psi, cos psi) in x and y."""
    env = short_env()
    obs, _ = env.reset(seed=0)
    com0 = env.backend.read().truth.com.copy()
    x0 = obs[0]
    for _ in range(6):
        obs, *_ = env.step(np.array([0.05]))
    com1 = env.backend.read().truth.com
    dx, dy = com1[0] - com0[0], com1[1] - com0[1]
    want = 0.05 * 0.3 * PSI_DIR
    assert dx == pytest.approx(want[0], rel=0.4) and dy == pytest.approx(want[1], rel=0.4)
    assert obs[0] - x0 == pytest.approx(dx, abs=0.003)   # the observation is the CoM x
    env.close()


def test_reset_option_sets_the_initial_com():
    """com_offset moves the CoM along psi before the first decision, either way."""
    env = short_env()
    x = {d: env.reset(seed=0, options={"com_offset": d})[0][0] for d in (-0.01, 0.0, 0.01)}
    assert x[0.01] - x[0.0] > 0.5 * 0.01 * PSI_DIR[0]
    assert x[0.0] - x[-0.01] > 0.5 * 0.01 * PSI_DIR[0]
    env.close()


def test_lunging_forward_terminates_with_the_penalty():
    """Driving the CoM forward at full speed ends the episode early with reward -5 and fell."""
    env = short_env()
    ret, term, trunc, info, obs = _episode(env, lambda o: SHORT_TASK.v_max)
    assert term and not trunc and info["fell"]
    assert obs[-1, 1] < SHORT_TASK.t_end
    assert ret <= SHORT_TASK.fall_penalty + SHORT_TASK.reward_scale * info["ball_speed"] ** 2
    assert info["end_reason"] != "time"
    env.close()


def test_model_error_changes_the_controllers_model_only():
    """--model-error (the paper's): the controller's model has the doubled hand, the robot
    (the backend's model and the DART plant) does not; a wrong model changes the punch."""
    nominal, wrong = short_env(), short_env(model_error="tip_mass_x2")
    wrong.reset(seed=0)
    assert wrong.controller.model.total_mass == pytest.approx(nominal.model.total_mass + 0.21)
    assert wrong.backend.model.total_mass == nominal.model.total_mass
    plant = wrong.backend.simulation.robot.getBodyNode("r_forearm").getMass()
    assert plant == pytest.approx(0.21)
    assert wrong.task_dict()["model_error"] == "tip_mass_x2"
    assert wrong.task_dict()["plant_error"] == "nominal"
    biased = short_env(model_error="body_com_x_plus_1cm")
    m0 = _episode(nominal, lambda o: 0.0)[3]["momentum"]
    m1 = _episode(biased, lambda o: 0.0)[3]["momentum"]
    assert m0 > 0 and m1 > 0 and not math.isclose(m0, m1, rel_tol=1e-3)
    with pytest.raises(PerturbationError, match="valid"):
        short_env(model_error="heavier")


def test_plant_error_changes_the_simulated_robot_only():
    """--plant-error: the DART robot has the doubled hand, the controller's model does not."""
    env = short_env(backend_options={"plant_error": "tip_mass_x2"})
    _episode(env, lambda o: 0.0)
    assert env.backend.simulation.robot.getBodyNode("r_forearm").getMass() == pytest.approx(0.42)
    assert env.controller.model.total_mass == pytest.approx(7.16)
    assert env.task_dict()["plant_error"] == "tip_mass_x2"
    assert env.task_dict()["model_error"] == "nominal"


def test_the_task_records_the_physics_step_its_backend_integrates_with():
    """learned.npz's task parameters name the physics step in use, not the default."""
    assert PunchEnv().task_dict()["physics_dt"] == pytest.approx(0.0002)
    half = PunchEnv(backend_options={"physics_dt": 0.0005})
    assert half.task_dict()["physics_dt"] == pytest.approx(0.0005)
