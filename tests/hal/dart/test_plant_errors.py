"""Plant error injection: the simulated robot differs, the controller's model does not."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from hoapstack.hal.dart.backend import DartBackend
from hoapstack.hal.dart.plant_errors import LinkPerturbation, PerturbationError
from hoapstack.hal.plant_errors import PlantErrorSpecError
from hoapstack.model import Hoap2Model

G = 9.81


@pytest.fixture(scope="module")
def model():
    return Hoap2Model()


def _quiet_frame(model, plant_error):
    backend = DartBackend(model, plant_error=plant_error)
    backend.configure()
    backend.activate()
    hold = backend.hold_command()
    for _ in range(300):
        backend.write(hold)
        backend.step()
    return backend, backend.read()


def _zmp(backend, frame) -> np.ndarray:
    return frame.sole_forces @ backend.sole_corner_positions() / frame.sole_forces.sum()


def test_tip_mass_x2_adds_the_forearm_mass(model):
    """Doubling the right forearm (hand) makes the robot 0.21 kg heavier: the soles feel it."""
    nominal_mass = model.total_mass
    backend, frame = _quiet_frame(model, "tip_mass_x2")
    forearm = backend.simulation.robot.getBodyNode("r_forearm").getMass()
    assert forearm == pytest.approx(0.42)
    assert frame.sole_forces.sum() == pytest.approx((nominal_mass + 0.21) * G, rel=0.005)
    assert backend.model.total_mass == nominal_mass  # the controller's model is untouched


def test_body_com_shift_moves_the_true_com_and_the_measured_zmp(model):
    """Shifting the torso CoM +1 cm in x moves the true CoM by m_torso / m * 1 cm (along the
    torso's x) from what the nominal model computes, and the sole ZMP follows the true CoM."""
    backend, frame = _quiet_frame(model, "body_com_x_plus_1cm")
    base = pin.XYZQUATToSE3(frame.truth.base_pose)
    nominal = model.com(frame.q, base)
    torso = backend.simulation.robot.getBodyNode("torso").getMass()
    expected = torso / model.total_mass * base.rotation @ np.array([0.01, 0.0, 0.0])  # 3.4 mm
    np.testing.assert_allclose(frame.truth.com - nominal, expected, atol=1e-6)
    zmp = _zmp(backend, frame)
    assert np.linalg.norm(zmp[:2] - frame.truth.com[:2]) < 1e-3
    assert zmp[0] - nominal[0] > 3e-3  # what a controller with the nominal model would miss


def test_unknown_link_or_preset_is_rejected(model):
    """A perturbation of a link the robot lacks, or an unknown preset, is a clear error."""
    with pytest.raises(PerturbationError, match="no link 'r_hand'"):
        DartBackend(model, plant_error=(LinkPerturbation("r_hand", 2.0),)).configure()
    with pytest.raises(PlantErrorSpecError, match="valid: nominal, tip_mass_x2"):
        DartBackend(model, plant_error="heavy")
    with pytest.raises(PerturbationError, match="mass_scale"):
        LinkPerturbation("torso", mass_scale=0.0)
