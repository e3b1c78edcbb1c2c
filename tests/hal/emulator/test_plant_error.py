"""The emulator's DART plant takes the plant-error presets: the serial robot is not the model."""

import pytest

from hoapstack.hal.emulator.assembly import EmulatorConfig, make_plant
from hoapstack.hal.emulator.exceptions import EmulatorError
from hoapstack.hal.plant_errors import PlantErrorSpecError
from hoapstack.model import Hoap2Model


def test_the_dart_plant_carries_the_preset_it_is_given():
    """masses +10 %: the emulated robot's soles carry 1.1 x the model's weight."""
    model = Hoap2Model()
    plant = make_plant("dart", model, None, plant_error="masses_plus_10pct")
    plant.servo(True)
    for _ in range(200):
        reading = plant.tick(None)
    assert reading.forces.sum() == pytest.approx(1.1 * model.total_mass * 9.81, rel=0.01)
    assert plant.backend.model.total_mass == model.total_mass


def test_bad_plant_errors_are_refused_before_the_link_exists(tmp_path):
    with pytest.raises(PlantErrorSpecError, match="unknown plant-error preset 'heavy'"):
        EmulatorConfig(tmp_path / "hoap2", plant="dart", plant_error="heavy")
    with pytest.raises(EmulatorError, match="needs --plant dart"):
        EmulatorConfig(tmp_path / "hoap2", plant="kinematic", plant_error="reality_gap")
    assert not (tmp_path / "hoap2").exists()
