"""The divergence checks on a made-up end-of-tick state: which joint or body, which message."""

from __future__ import annotations

import numpy as np
import pytest

from hoapstack.hal.dart.state.divergence import check
from hoapstack.hal.dart.state.tick import TickState
from hoapstack.hal.exceptions import SimulationDiverged

JOINTS = ("a", "b", "c")


def _state(p=None, v=None, target=None) -> TickState:
    p = np.zeros(9) if p is None else np.asarray(p, dtype=float)
    v = np.zeros(9) if v is None else np.asarray(v, dtype=float)
    return TickState(p, v, p[6:], v[6:], target)


def _check(state: TickState) -> None:
    check(state, 0.001, max_joint_speed=100.0, max_body_speed=20.0, joint_names=JOINTS,
          dof_name=lambda i: "torso" if i < 6 else JOINTS[i - 6])


def _raises(state: TickState, message: str) -> SimulationDiverged:
    with pytest.raises(SimulationDiverged) as err:
        _check(state)
    assert str(err.value) == message
    return err.value


def test_a_quiet_state_passes():
    _check(_state(target=(np.zeros(3), np.zeros(3))))


def test_first_non_finite_dof_is_named_with_its_value():
    p, v = np.zeros(9), np.zeros(9)
    v[7], p[8] = np.nan, np.inf
    err = _raises(_state(p, v), "simulation diverged at t = 0.0010 s: state of 'b' is nan")
    assert (err.what, err.quantity) == ("b", "state")
    p[2] = -np.inf  # a root DOF: the torso
    _raises(_state(p, v), "simulation diverged at t = 0.0010 s: state of 'torso' is -inf")


def test_fastest_joint_above_the_limit_is_named():
    v = np.zeros(9)
    v[6], v[8] = 120.0, -150.0
    _raises(_state(v=v), "simulation diverged at t = 0.0010 s: velocity of 'c' is -150")


def test_torso_and_ball_speeds():
    v = np.zeros(9)
    v[3:6] = (30.0, 40.0, 0.0)
    _raises(_state(v=v), "simulation diverged at t = 0.0010 s: speed of 'torso' is 50")
    fast = np.array([0.0, 0.0, 21.0])
    _raises(_state(target=(np.zeros(3), fast)),
            "simulation diverged at t = 0.0010 s: speed of 'ball' is 21")
    _raises(_state(target=(np.full(3, np.nan), np.zeros(3))),
            "simulation diverged at t = 0.0010 s: state of 'ball' is nan")


def test_the_car_is_named_as_the_car():
    with pytest.raises(SimulationDiverged, match="speed of 'car' is 25"):
        check(_state(target=(np.zeros(3), np.array([25.0, 0.0, 0.0]))), 0.001,
              max_joint_speed=100.0, max_body_speed=20.0, joint_names=JOINTS,
              dof_name=lambda i: "torso", target_name="car")


def test_the_compiled_test_says_diverged_exactly_when_a_check_fails():
    """diverged() (the one call each tick makes) against the checks' numpy: random states
    with non-finite entries, fast joints, a fast torso or target, with and without one."""
    from hoapstack.hal.dart.state.divergence import _NONE, diverged

    rng = np.random.default_rng(0)
    for _ in range(400):
        p, v = rng.normal(size=9), rng.normal(size=9) * rng.choice([1.0, 60.0])
        for a in (p, v):
            if rng.random() < 0.15:
                a[rng.integers(9)] = rng.choice([np.nan, np.inf, -np.inf])
        target = None
        if rng.random() < 0.7:
            target = (rng.normal(size=3), rng.normal(size=3) * rng.choice([1.0, 15.0]))
            if rng.random() < 0.1:
                target[rng.integers(2)][rng.integers(3)] = np.nan
        state = _state(p, v, target)
        try:
            _check(state)
            failed = False
        except SimulationDiverged:
            failed = True
        tp, tv = target if target is not None else (_NONE, _NONE)
        assert diverged(p, v, state.dq, tp, tv, 100.0, 20.0) == failed
