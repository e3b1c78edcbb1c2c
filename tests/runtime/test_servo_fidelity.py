"""The explicit servo on 0.5 ms steps (training's) behaves like the 0.2 ms reference servo;
the implicit servo does not, and the fidelity check says why (hoapstack.bench.fidelity)."""

from __future__ import annotations

import pytest

from hoapstack.bench import fidelity
from hoapstack.constants import TRAINING_PHYSICS_DT
from hoapstack.wholebody.safety import SafetyLimits

# the 0.5 ms step is the training step (hoapstack.constants.TRAINING_PHYSICS_DT): its test
# runs in the default suite (about a minute: push, punch and eval on both settings); the
# implicit servo's stays slow; `hoapstack bench fidelity` makes the same check by hand
pytestmark = [pytest.mark.timeout(900)]

REFERENCE = fidelity.REFERENCE  # the explicit PD at 0.2 ms


@pytest.fixture(scope="module")
def reference():
    return fidelity.measure(REFERENCE, runs=2)


def test_the_training_step_passes_against_the_reference(reference):
    """Push and punch survive, ball momentum within 2 %, eval of learned.npz within 3 %,
    no chatter; saturated time at the limit within a factor 2 of the reference's."""
    candidate = fidelity.measure({"physics_dt": TRAINING_PHYSICS_DT}, runs=2)
    ok = fidelity.verdict(candidate, reference, SafetyLimits().chatter_max)
    assert all(ok.values()), ok
    punch, ref = candidate["punch"], reference["punch"]
    assert punch["ball_momentum"] == pytest.approx(ref["ball_momentum"], rel=0.02)
    assert punch["saturated_s"] <= 2.0 * ref["saturated_s"] + 1e-3
    assert candidate["push"]["saturated_s"] <= 2.0 * reference["push"]["saturated_s"] + 1e-3


@pytest.mark.slow
def test_the_implicit_servo_fails_and_the_check_names_the_chatter(reference):
    """DART's implicit joint damper at 1 ms: wrong statics and a chattering start, which the
    safety monitor trips on; the check fails on chatter and on the punch."""
    candidate = fidelity.measure({"servo_model": "implicit"}, runs=1)
    ok = fidelity.verdict(candidate, reference, SafetyLimits().chatter_max)
    assert not ok["punch_no_chatter"] and not ok["punch_momentum"]
    assert "joint chatter" in (candidate["punch"]["safety_trip"] or "")
