"""The kinematic mock: lag, static sole forces, fault injection."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hoapstack.hal.exceptions import BackendFault, HalError, LifecycleError
from hoapstack.hal.lifecycle import State
from hoapstack.hal.mock import InjectedFault, MockBackend, MockConfig, MockFaults
from hoapstack.hal.types import Health, JointCommand
from hoapstack.model import Hoap2Model


@pytest.fixture(scope="module")
def model():
    return Hoap2Model()


def _active(model, **kw) -> MockBackend:
    backend = MockBackend(model, **kw)
    backend.configure()
    backend.activate()
    return backend


def test_first_order_lag_matches_exponential(model):
    """With lag tau a step command is approached as 1 - exp(-t / tau)."""
    tau = 0.02
    backend = _active(model, lag=tau)
    i = model.joint_index("r_elbow")
    q0 = backend.read().q.copy()
    target = q0.copy()
    target[i] -= 0.004  # below the per-tick clamp, so the step goes through unclipped
    for _ in range(30):
        backend.write(JointCommand(target))
        backend.step()
    frame = backend.read()
    expected = 1 - math.exp(-30 * 1e-3 / tau)
    assert (q0[i] - frame.q[i]) / 0.004 == pytest.approx(expected, rel=1e-9)
    assert backend.clamp.counts.total == 0


def test_zero_lag_commands_become_state(model):
    """Without lag the state is the applied command and dq its rate."""
    backend = _active(model)
    target = backend.read().q + 0.003
    applied = backend.write(JointCommand(target))
    backend.step()
    frame = backend.read()
    np.testing.assert_array_equal(frame.q, applied.q_target)
    np.testing.assert_allclose(frame.dq, 3.0, rtol=1e-9)


def test_static_sole_forces_put_zmp_at_com(model):
    """The mock's ZMP from the eight forces is the model CoM's ground projection; sum is m g."""
    backend = _active(model)
    i = model.joint_index("waist")
    q = backend.read().q.copy()
    for _ in range(20):  # lean the upper body forward so the CoM moves
        q[i] += 0.004
        backend.write(JointCommand(q))
        backend.step()
    frame = backend.read()
    base = model.standing_base(frame.q)
    corners = model.sole_corners(frame.q, base)
    zmp = frame.sole_forces @ corners / frame.sole_forces.sum()
    com = model.com(frame.q, base)
    np.testing.assert_allclose(zmp[:2], com[:2], atol=1e-9)
    assert frame.sole_forces.sum() == pytest.approx(model.total_mass * 9.81)
    assert frame.truth.com[0] > backend.read().truth.com[0] - 1e-12


def test_dropped_and_stale_frames_repeat_old_data_with_flags(model):
    """Dropped and stale reports repeat the previous state and say so in the health word."""
    backend = _active(model, faults=MockFaults(drop_rate=0.2, stale_rate=0.2, late_rate=0.2,
                                               seed=3))
    q = backend.read().q.copy()
    seen = {Health.DROPPED: 0, Health.STALE: 0, Health.LATE: 0}
    previous = backend.read()
    before = dict(backend.injected)
    for k in range(500):
        q[0] += 0.001 * (1 if k % 100 < 50 else -1)
        backend.write(JointCommand(q))
        backend.step()
        frame = backend.read()
        for flag in seen:
            if frame.health & flag:
                seen[flag] += 1
        if frame.health & (Health.DROPPED | Health.STALE):
            np.testing.assert_array_equal(frame.q, previous.q)
            assert frame.t == previous.t
        elif frame.health & Health.LATE:
            assert frame.t == pytest.approx(backend.ticks * 1e-3 - 1e-3)
        previous = frame
    # the draws are seeded: rates near 20 %, 16 % and 13 % (drop takes precedence)
    assert 60 < seen[Health.DROPPED] < 140
    assert 40 < seen[Health.STALE] < 120
    assert 30 < seen[Health.LATE] < 110
    counted = {k: backend.injected[k] - before[k] for k in before}
    assert counted == {"dropped": seen[Health.DROPPED], "stale": seen[Health.STALE],
                       "late": seen[Health.LATE]}


def test_injected_fault_drives_error_state(model):
    """A scheduled fault raises on that tick, enters ERROR with the reason, blocks writes."""
    backend = _active(model, faults=MockFaults(fault_at_tick=5))
    hold = backend.hold_command()
    for _ in range(4):
        backend.write(hold)
        backend.step()
    with pytest.raises(InjectedFault):
        backend.step()
    assert backend.state is State.ERROR
    assert "tick 5" in backend.error_reason
    assert backend.read().health & Health.FAULT
    with pytest.raises(LifecycleError, match="cannot write in state ERROR"):
        backend.write(hold)
    backend.reset()
    assert backend.state is State.UNCONFIGURED


def test_bad_fault_rates_are_rejected():
    """A probability outside [0, 1] is refused with the field named."""
    with pytest.raises(HalError, match="drop_rate"):
        MockFaults(drop_rate=1.5)


def test_subclass_bug_becomes_backend_fault(model):
    """A non-HAL exception inside the backend is reported as BackendFault and ERROR."""
    backend = _active(model)
    backend.sim.q = None  # corrupt the state: the next step fails inside the backend
    with pytest.raises(BackendFault, match="TypeError"):
        backend.step()
    assert backend.state is State.ERROR


def test_configure_makes_a_fresh_state(model):
    """The state is made on configure: none before, and a reset + configure starts over."""
    backend = MockBackend(model, MockConfig(faults=MockFaults(fault_at_tick=2)))
    assert backend.sim is None and backend.q_start is None
    backend.configure()
    backend.activate()
    q_start = backend.q_start.copy()
    target = backend.read().q + 0.004
    backend.write(JointCommand(target))
    backend.step()
    assert np.abs(backend.read().q - q_start).max() == pytest.approx(0.004)
    backend.write(JointCommand(target))
    with pytest.raises(InjectedFault):
        backend.step()
    backend.reset()
    backend.configure()
    np.testing.assert_array_equal(backend.read().q, q_start)
    np.testing.assert_array_equal(backend.sim.q_cmd, q_start)
    assert backend.state is State.INACTIVE
