"""Shared fixtures. No tests/__init__.py on purpose: dartpy installs a package named `tests`."""

from __future__ import annotations

import pytest

from hoapstack.calibration import load_calibration
from hoapstack.model import Hoap2Model


@pytest.fixture(scope="session")
def model() -> Hoap2Model:
    return Hoap2Model()


@pytest.fixture(scope="session")
def calibration(model):
    return load_calibration(model.joint_names)


@pytest.fixture(scope="session")
def crouched(calibration):
    return calibration.posture("crouched")
