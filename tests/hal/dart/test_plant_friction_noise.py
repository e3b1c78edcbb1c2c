"""Joint friction and sensor noise of the plant errors: each changes what it names and nothing
else (DART, lock-stepped, simulated time)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from hoapstack.hal.dart.backend import DartBackend
from hoapstack.hal.dart.friction import SMOOTHING_SPEED
from hoapstack.hal.exceptions import HalError
from hoapstack.hal.plant_errors import PlantErrors, PlantErrorSpecError, plant_presets
from hoapstack.hal.types import JointCommand

JOINT = "l_shoulder_yaw"  # an arm joint the stance leaves free to swing (-1.59 ... 1.59 rad)


def _ramp(model, plant, speed: float, ticks: int = 150):
    """Ramp JOINT at ``speed`` [rad/s] with its feed-forward velocity from the stance; the
    backend and the lag q_cmd - q [rad] after each tick."""
    b = DartBackend(model, plant_error=plant)
    b.configure()
    b.activate()
    j = model.joint_index(JOINT)
    q, dq, lag = np.array(b.hold_command().q_target), np.zeros(len(model.joint_names)), []
    dq[j] = speed
    for _ in range(ticks):
        q[j] += speed * 1e-3
        b.write(JointCommand(q.copy(), dq.copy()))
        b.step()
        lag.append(q[j] - b.simulation.state.q[j])
    return b, np.array(lag)


@pytest.mark.parametrize("speed", [0.5, 1.0])
def test_joint_friction_lags_a_ramp_by_b_w_plus_f_c_over_k_p(model, speed):
    """Steady ramp q' = w with feed-forward: the servo's torque k_p (q_cmd - q) pushes through
    the friction, so the lag grows by (b w + f_c tanh(w / w_s)) / k_p over the nominal
    robot's; the readings stay true and nothing else changes."""
    f_c, b_v = 0.05, 0.05
    plant = PlantErrors(joint_coulomb_friction=f_c, joint_viscous_friction=b_v)
    b0, lag0 = _ramp(model, "nominal", speed)
    b1, lag1 = _ramp(model, plant, speed)
    kp = float(b1.servo.kp[model.joint_index(JOINT)])
    expected = (b_v * speed + f_c * np.tanh(speed / SMOOTHING_SPEED)) / kp
    extra = (lag1 - lag0)[-50:]  # steady: the last 50 ms
    assert extra.mean() == pytest.approx(expected, rel=0.03)
    assert extra.std() < 0.05 * expected
    np.testing.assert_array_equal(b1.read().q, b1.simulation.state.q)  # sensors true
    np.testing.assert_array_equal(b1.servo.kp, b0.servo.kp)  # gains untouched
    mass = [b.simulation.robot.getMass() for b in (b0, b1)]
    assert mass[0] == mass[1]
    b0.close(), b1.close()


def test_friction_too_stiff_for_the_step_is_refused(model):
    """f_c / w acts as a damper near rest: past the explicit bound 2 I_a / dt it is refused."""
    with pytest.raises(HalError, match="joint friction too stiff"):
        DartBackend(model, plant_error=PlantErrors(joint_coulomb_friction=0.2)).configure()
    with pytest.raises(PlantErrorSpecError, match="joint_viscous_friction must be"):
        PlantErrors(joint_viscous_friction=-1.0)


NOISE = PlantErrors(encoder_noise=1e-4, gyro_noise=0.004, accel_noise=0.03,
                    sole_force_noise=0.2, noise_seed=7)


def _frames(model, plant, ticks: int = 400):
    b = DartBackend(model, plant_error=plant)
    b.configure()
    b.activate()
    hold = JointCommand(np.array(b.simulation.state.q))  # the true posture: a noisy
    frames = [b.read()]                                 # reading would hold elsewhere
    for _ in range(ticks):
        b.write(hold)
        b.step()
        frames.append(b.read())
    state = b.state_hash()
    b.close()
    return frames, state


def _stack(frames, name):
    return np.array([np.asarray(getattr(f, name)) for f in frames])


@pytest.fixture(scope="module")
def nominal_frames(model):
    return _frames(model, "nominal")


def test_sensor_noise_has_its_deviations_and_leaves_the_physics_alone(model, nominal_frames):
    """Each reading's error has mean ~0 and the given deviation (400 ticks: within 8 %);
    the simulated robot is bit for bit the nominal one."""
    f0, state0 = nominal_frames
    f1, state1 = _frames(model, NOISE)
    assert state1 == state0
    for name, sigma in (("q", NOISE.encoder_noise), ("gyro", NOISE.gyro_noise),
                        ("accel", NOISE.accel_noise), ("sole_forces", NOISE.sole_force_noise)):
        e = _stack(f1, name) - _stack(f0, name)
        assert e.std() == pytest.approx(sigma, rel=0.08), name
        assert abs(e.mean()) < 4 * sigma / np.sqrt(e.size), name
    # one draw per tick: reading a frame twice gives the same noise
    b = DartBackend(model, plant_error=NOISE)
    b.configure()
    np.testing.assert_array_equal(b.read().q, b.read().q)
    np.testing.assert_array_equal(b.read().q, f1[0].q)
    b.close()


def test_each_noise_field_changes_only_its_reading(model, nominal_frames):
    f0, _ = nominal_frames
    fields = {"encoder_noise": "q", "gyro_noise": "gyro", "accel_noise": "accel",
              "sole_force_noise": "sole_forces"}
    for field, reading in fields.items():
        f1, _ = _frames(model, PlantErrors(**{field: getattr(NOISE, field)}), ticks=20)
        for other in fields.values():
            same = np.array_equal(_stack(f1, other), _stack(f0[:21], other))
            assert same == (other != reading), (field, other)
        np.testing.assert_array_equal(_stack(f1, "dq"), _stack(f0[:21], "dq"))


def test_the_noise_is_reproducible_by_its_seed(model):
    a, _ = _frames(model, NOISE, ticks=20)
    b, _ = _frames(model, NOISE, ticks=20)
    c, _ = _frames(model, replace(NOISE, noise_seed=8), ticks=20)
    np.testing.assert_array_equal(_stack(a, "q"), _stack(b, "q"))
    assert not np.array_equal(_stack(a, "q"), _stack(c, "q"))


def test_reality_gap_carries_friction_and_noise():
    gap = plant_presets()["reality_gap"]
    assert gap.has_friction and gap.noisy
    assert gap.joint_coulomb_friction == 0.02 and gap.sole_force_noise == 0.2
