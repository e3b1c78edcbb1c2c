"""The backend contract, checked on every in-process backend: lifecycle, misuse, clamps."""

from __future__ import annotations

import numpy as np
import pytest

from hoapstack.hal.exceptions import CommandError, LifecycleError, UnknownBackend
from hoapstack.hal.lifecycle import State
from hoapstack.hal.registry import make_backend, names
from hoapstack.hal.types import SOLE_FORCE_ORDER, JointCommand
from hoapstack.model import Hoap2Model

BACKENDS = ("mock", "dart")


@pytest.fixture(scope="module")
def model():
    return Hoap2Model()


@pytest.fixture(params=BACKENDS)
def backend(request, model):
    robot = make_backend(request.param, model)
    yield robot
    robot.close()


def _active(backend):
    backend.configure()
    backend.activate()
    return backend


def test_registry_knows_mock_and_dart_and_rejects_others():
    """make_backend builds the registered names; an unknown one lists the valid names."""
    assert {"mock", "dart"} <= set(names())
    with pytest.raises(UnknownBackend, match="valid: mock, dart"):
        make_backend("nope")


def test_read_before_configure_raises(backend):
    """Reading an unconfigured backend is a lifecycle error naming the allowed states."""
    with pytest.raises(LifecycleError, match="cannot read in state UNCONFIGURED"):
        backend.read()


def test_write_before_activate_raises(backend, model):
    """A configured but inactive backend refuses commands."""
    backend.configure()
    assert backend.state is State.INACTIVE
    frame = backend.read()
    with pytest.raises(LifecycleError, match="cannot write in state INACTIVE"):
        backend.write(JointCommand(frame.q))


def test_frame_shapes_and_read_only(backend, model):
    """A frame has 21 joints, 8 sole forces, 3-axis IMU, and its arrays cannot be written."""
    frame = _active(backend).read()
    assert frame.q.shape == frame.dq.shape == (len(model.joint_names),)
    assert frame.sole_forces.shape == (len(SOLE_FORCE_ORDER),)
    assert frame.gyro.shape == frame.accel.shape == (3,)
    with pytest.raises(ValueError):
        frame.q[0] = 1.0


def test_wrong_length_command_raises(backend):
    """A command with the wrong number of joints is refused with its shape."""
    _active(backend)
    with pytest.raises(CommandError, match="21 values"):
        backend.write(JointCommand(np.zeros(20)))
    assert backend.state is State.ACTIVE  # misuse is the caller's error, not a robot fault


def test_nan_command_raises_naming_the_joint(backend, model):
    """A NaN target is refused and the message names the joint."""
    q = _active(backend).read().q.copy()
    q[model.joint_index("l_knee")] = np.nan
    with pytest.raises(CommandError, match="l_knee"):
        backend.write(JointCommand(q))


def test_clamps_act_and_are_counted(backend, model):
    """Step, position and velocity clamps limit the command and each one is counted."""
    _active(backend)
    q = backend.read().q.copy()
    i, j = model.joint_index("r_elbow"), model.joint_index("waist")
    target = q.copy()
    target[i] += 1.0  # far: the per-tick step clamp acts
    dq = np.zeros_like(q)
    dq[j] = 100.0  # beyond the velocity limit
    applied = backend.write(JointCommand(target, dq))
    assert applied.q_target[i] == pytest.approx(q[i] + 0.005)  # 5 rad/s x 1 ms
    assert applied.dq_ff[j] == pytest.approx(model.velocity_limit[j])
    counts = backend.clamp.counts
    assert counts.step[i] == 1 and counts.velocity[j] == 1 and counts.total == 2
    # keep pushing past the joint's upper limit: the position clamp takes over there
    for _ in range(400):
        applied = backend.write(JointCommand(target + 10.0 * (np.arange(len(q)) == i)))
        backend.step()
    assert applied.q_target[i] == pytest.approx(model.upper[i])
    assert counts.position[i] > 0
    assert backend.clamp.counts.as_dict(model.joint_names)["position"]["r_elbow"] > 0


def test_commanded_joint_moves_in_model_order(backend, model):
    """Commanding one joint (by model index) moves that joint in the frame and not the others."""
    _active(backend)
    q0 = backend.read().q.copy()
    i = model.joint_index("l_shoulder_roll")
    target = q0.copy()
    for _ in range(60):
        target[i] = min(target[i] + 0.004, q0[i] + 0.2)
        backend.write(JointCommand(target))
        backend.step()
    for _ in range(200):
        backend.write(JointCommand(target))
        backend.step()
    q = backend.read().q
    assert q[i] - q0[i] == pytest.approx(0.2, abs=0.01)
    others = np.delete(np.abs(q - q0), i)
    assert others.max() < 0.01


def test_lifecycle_round_trip(backend):
    """configure -> activate -> deactivate -> activate -> close; close is idempotent."""
    with backend:
        backend.activate()
        backend.step()
        backend.deactivate()
        assert backend.state is State.INACTIVE
        backend.activate()
        assert backend.state is State.ACTIVE
    assert backend.state is State.FINALIZED
    backend.close()
    with pytest.raises(LifecycleError):
        backend.read()


def test_time_stamps_advance_one_tick_per_step(backend):
    """Each step advances the frame stamp by exactly one 1 ms tick (simulated time)."""
    _active(backend)
    t0 = backend.read().t
    hold = backend.hold_command()
    for _ in range(7):
        backend.write(hold)
        backend.step()
    assert backend.read().t - t0 == pytest.approx(7e-3, abs=1e-12)
