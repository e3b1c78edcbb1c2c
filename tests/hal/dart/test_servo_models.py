"""The servo models and physics steps of the DART robot: validation, the torque limit of
the implicit servo, and chatter past the explicit PD's stability bound (simulated time)."""

from __future__ import annotations

import numpy as np
import pytest

from hoapstack.hal.dart.backend import DartBackend
from hoapstack.hal.dart.world import DartConfig
from hoapstack.hal.exceptions import HalError
from hoapstack.model import Hoap2Model
from hoapstack.wholebody.controller import Controller
from hoapstack.wholebody.safety import ChatterMeter


@pytest.fixture(scope="module")
def model():
    return Hoap2Model()


def test_each_servo_model_has_its_step():
    assert DartConfig().step == pytest.approx(2e-4) and DartConfig().substeps == 5
    implicit = DartConfig(servo_model="implicit")
    assert implicit.step == pytest.approx(1e-3) and implicit.substeps == 1
    assert DartConfig(physics_dt=5e-4).substeps == 2


@pytest.mark.parametrize("fields, needle", [
    ({"servo_model": "spring"}, "servo_model must be one of explicit, implicit"),
    ({"physics_dt": 3e-4}, "physics_dt must divide the 0.001 s tick"),
    ({"physics_dt": 2e-3}, "physics_dt must be in (0, 0.001] s"),
    ({"physics_dt": -1e-4}, "physics_dt must be in (0, 0.001] s"),
])
def test_bad_settings_are_refused_by_name(fields, needle):
    with pytest.raises(HalError, match=None) as err:
        DartConfig(**fields)
    assert needle in str(err.value) and "\n" not in str(err.value)


def _elbow_speed_after_a_big_step(model, **fields) -> tuple[float, int]:
    """r_elbow's speed [rad/s] 1 ms after its target jumps by 1 rad, and the saturations."""
    backend = DartBackend(model, **fields)
    backend.configure()
    sim = backend.simulation
    j = model.joint_names.index("r_elbow")
    q = np.array(sim.q_cmd)
    q[j] += 1.0  # k_p * 1 rad = 400 N m asked of a 4 N m servo
    sim.set_target(q, None)
    sim.advance(0.001)
    speed = abs(float(sim.state.dq[j]))
    saturations = int(sim.servo.saturated[j])
    backend.close()
    return speed, saturations


def test_implicit_servo_keeps_the_torque_limit(model):
    """A 1 rad target step: the implicit servo accelerates the elbow as the clipped explicit
    PD does (its spring would apply 100 times the limit), and counts the saturation."""
    explicit, n_explicit = _elbow_speed_after_a_big_step(model, physics_dt=2e-4)
    implicit, n_implicit = _elbow_speed_after_a_big_step(model, servo_model="implicit")
    assert n_explicit == 5 and n_implicit == 1  # every physics step of the tick
    assert implicit == pytest.approx(explicit, rel=0.15)
    assert implicit < 3.0  # ~4 N m on ~2e-3 kg m^2 for 1 ms; unclipped it would be ~100x


def test_implicit_servo_goes_back_on_its_spring(model):
    backend = DartBackend(model, servo_model="implicit")
    backend.configure()
    sim = backend.simulation
    j = model.joint_names.index("r_elbow")
    dof = sim.robot.getDof(int(sim.dof_index[j]))
    q = np.array(sim.q_cmd)
    q[j] += 1.0
    sim.set_target(q, None)
    sim.advance(0.001)
    assert dof.getSpringStiffness() == 0.0  # off its spring while saturated
    sim.set_target(sim.state.q, None)  # hold where it is: within the limit once stopped
    for k in range(50):
        sim.advance(0.002 + k * 0.001)
    assert dof.getSpringStiffness() == pytest.approx(400.0)
    assert dof.getDampingCoefficient() == pytest.approx(5.0)
    backend.close()


def test_chatter_meter_sees_high_frequencies_only():
    """A 2 Hz joint swing of 1 rad/s reads ~0; a 250 Hz ripple of 0.1 rad/s reads its RMS."""
    t = np.arange(600) * 1e-3
    slow, fast = ChatterMeter(1, 1e-3, 0.05), ChatterMeter(1, 1e-3, 0.05)
    for tk in t:
        slow.update(np.array([np.sin(2 * np.pi * 2 * tk)]))
        fast.update(np.array([0.1 * np.sin(2 * np.pi * 250 * tk)]))
    assert slow.peak < 0.002
    assert fast.value == pytest.approx(0.1 / np.sqrt(2), rel=0.1)


def test_an_explicit_pd_past_its_bound_chatters_and_the_monitor_trips(model):
    """k_d = 5 at a 1 ms explicit step (bound 2 I_a / dt = 4): the robot stands, chattering,
    and the safety monitor names the chatter; at 0.5 ms (bound 8) it does not trip."""
    for fields, chatters in (({"physics_dt": 1e-3}, True), ({"physics_dt": 5e-4}, False)):
        backend = DartBackend(model, **fields)
        backend.configure()
        backend.activate()
        controller = Controller(model)
        for _ in range(300):
            backend.write(controller.tick(backend.read()))
            backend.step()
        frame = backend.read()
        assert frame.truth.base_pose[2] > 0.2  # standing either way: fall checks see nothing
        if chatters:
            assert controller.tripped is not None and "joint chatter" in controller.tripped
            assert controller.chatter.peak > 2.0
            assert backend.torque_saturations() > 1000
        else:
            assert controller.tripped is None and controller.chatter.peak < 0.1
        backend.close()
