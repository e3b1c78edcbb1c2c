"""Refactors change no behaviour: a fixed 3 s punch and a 1 N s push against a stored reference.

The reference (``tests/data/behaviour_reference.npz``) was recorded at 2b8d986, before the
package was reorganised, by ``python tools/behaviour_reference.py OUT.npz`` (the same
scenarios as this test). Joint angles are compared every 5th tick to 1e-9 rad.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
REFERENCE = ROOT / "tests" / "data" / "behaviour_reference.npz"


def _tool():
    spec = importlib.util.spec_from_file_location("behaviour_reference",
                                                  ROOT / "tools" / "behaviour_reference.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def reference():
    with np.load(REFERENCE) as data:
        return {k: data[k] for k in data.files}


@pytest.mark.parametrize("name", ["punch", "push"])
def test_scenario_matches_the_reference(name, reference):
    """Same fall verdict, same ball momentum (1e-6 kg m/s), same joint trajectory (1e-9 rad)."""
    run = _tool().SCENARIOS[name]()
    assert run["fell"] == bool(reference[f"{name}_fell"])
    expected = float(reference[f"{name}_ball_momentum"])
    if np.isnan(expected):
        assert np.isnan(run["ball_momentum"])
    else:
        assert run["ball_momentum"] == pytest.approx(expected, abs=1e-6)
    q, q_ref = run["q"], reference[f"{name}_q"]
    assert q.shape == q_ref.shape
    assert np.max(np.abs(q - q_ref)) <= 1e-9
