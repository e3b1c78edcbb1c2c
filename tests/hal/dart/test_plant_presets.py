"""The plant-error presets (issue 15): each changes the part of the simulated robot it names
and nothing else; the controller's model is never touched."""

from __future__ import annotations

import numpy as np
import pytest

from hoapstack.hal.dart.backend import DartBackend
from hoapstack.hal.plant_errors import (
    ENCODER_OFFSETS,
    RAD_PER_COUNT,
    SOLE_BIASES,
    SOLE_GAINS,
    PlantErrors,
    plant_presets,
)
from hoapstack.model import Hoap2Model

G = 9.81
NOMINAL = PlantErrors()
# what each preset may change: links, servo, sensors (sole forces), encoders, latency,
# friction, noise
KINDS = {
    "nominal": set(), "tip_mass_x2": {"links"}, "body_com_x_plus_1cm": {"links"},
    "body_com_x_minus_1cm": {"links"}, "body_com_y_plus_1cm": {"links"},
    "body_com_y_minus_1cm": {"links"}, "masses_plus_10pct": {"links"},
    "masses_minus_10pct": {"links"}, "servo_gains_minus_20pct": {"servo"},
    "sole_force_errors": {"sensors"}, "encoder_offsets": {"encoders"},
    "latency_2ms": {"latency"},
    "reality_gap": {"links", "servo", "sensors", "encoders", "latency", "friction", "noise"},
}


def _kinds(p: PlantErrors) -> set[str]:
    changed = {"links": p.links != (), "servo": p.servo_gain_scale != 1.0,
               "sensors": (p.sole_force_gain, p.sole_force_bias)
               != (NOMINAL.sole_force_gain, NOMINAL.sole_force_bias),
               "encoders": p.encoder_offset != NOMINAL.encoder_offset,
               "latency": p.latency_ticks != 0, "friction": p.has_friction,
               "noise": p.noisy}
    return {k for k, v in changed.items() if v}


@pytest.fixture(scope="module")
def model():
    return Hoap2Model()


def _held(model, preset, ticks=300, hold=None):
    """A backend holding ``hold`` (its own hold command if None) for ``ticks`` ticks;
    (backend, last frame)."""
    b = DartBackend(model, plant_error=preset)
    b.configure()
    b.activate()
    hold = hold if hold is not None else b.hold_command()
    for _ in range(ticks):
        b.write(hold)
        b.step()
    return b, b.read()


def test_every_preset_changes_only_what_it_names():
    assert set(plant_presets()) == set(KINDS)
    for name, p in plant_presets().items():
        assert _kinds(p) == KINDS[name], name


def test_link_presets_change_the_mass_the_soles_carry(model):
    """All masses +-10 %: the soles carry 1.1 / 0.9 of the weight; the model keeps 7.16 kg."""
    for name, scale in (("masses_plus_10pct", 1.1), ("masses_minus_10pct", 0.9)):
        b, f = _held(model, name)
        assert f.sole_forces.sum() == pytest.approx(scale * model.total_mass * G, rel=0.01)
        assert b.model.total_mass == model.total_mass
        b.close()


def test_torso_com_in_y_moves_the_true_com_sideways(model):
    """Torso CoM +-1 cm in y: the true CoM moves m_torso / m x 1 cm = 3.4 mm to the side."""
    b0, f0 = _held(model, "nominal")
    for name, sign in (("body_com_y_plus_1cm", 1.0), ("body_com_y_minus_1cm", -1.0)):
        b, f = _held(model, name)
        dy = f.truth.com[1] - f0.truth.com[1]
        assert dy == pytest.approx(sign * 2.46 / model.total_mass * 0.01, abs=3e-4)
        b.close()
    b0.close()


def test_servo_gains_are_scaled_and_the_robot_sags_more(model):
    b0, f0 = _held(model, "nominal")
    b, f = _held(model, "servo_gains_minus_20pct")
    np.testing.assert_allclose(b.servo.kp, 0.8 * b0.servo.kp)
    np.testing.assert_allclose(b.servo.kd, 0.8 * b0.servo.kd)
    sag0 = np.abs(np.asarray(f0.q) - b0.hold_command().q_target).max()
    sag = np.abs(np.asarray(f.q) - b.hold_command().q_target).max()
    assert sag > sag0  # weaker servos give way more under the same load
    np.testing.assert_array_equal(f.q, b.simulation.state.q)  # the sensors are true
    b.close(), b0.close()


def test_sole_sensor_errors_rewrite_the_readings_not_the_physics(model):
    """f_meas = g f + b on each sensor; the physics (true state) is the nominal robot's."""
    b0, f0 = _held(model, "nominal")
    b, f = _held(model, "sole_force_errors")
    np.testing.assert_allclose(f.sole_forces, np.array(SOLE_GAINS) * f0.sole_forces
                               + np.array(SOLE_BIASES), atol=1e-9)
    np.testing.assert_array_equal(f.truth.com, f0.truth.com)
    np.testing.assert_array_equal(f.q, f0.q)
    b.close(), b0.close()


def test_encoder_offsets_shift_the_reading_and_the_held_angle(model):
    """q_meas = q + o, and the servo closing its loop on that encoder holds q_cmd - o (in
    the open chains, the arms: the legs close a loop through the floor and share the load)."""
    assert max(abs(o) for o in ENCODER_OFFSETS) == pytest.approx(3 * RAD_PER_COUNT)
    b0, f0 = _held(model, "nominal")
    b, f = _held(model, "encoder_offsets", hold=b0.hold_command())
    o = np.array(ENCODER_OFFSETS)
    np.testing.assert_allclose(np.asarray(f.q) - b.simulation.state.q, o, atol=1e-15)
    held = b.simulation.state.q - b0.simulation.state.q  # the same command, true angles
    arms = [i for i, n in enumerate(model.joint_names)
            if not any(k in n for k in ("hip", "knee", "ankle"))]
    assert len(arms) >= 9
    np.testing.assert_allclose(held[arms], -o[arms], atol=2e-5)
    b.close(), b0.close()


def test_latency_applies_each_command_two_ticks_late(model):
    """The servo target follows the commands written, 2 ticks late (1 tick = 1 ms)."""
    targets = {}
    for name in ("nominal", "latency_2ms"):
        b = DartBackend(model, plant_error=name)
        b.configure()
        b.activate()
        hold = b.hold_command()
        seen = []
        for k in range(12):
            q = np.array(hold.q_target)
            q[0] += 0.001 * k  # a ramp: every command differs
            b.write(type(hold)(q))
            b.step()
            seen.append(b.simulation.q_cmd[0])
        targets[name] = np.array(seen)
        b.close()
    np.testing.assert_allclose(targets["latency_2ms"][2:], targets["nominal"][:-2], atol=1e-12)
