"""The backend contract on the serial backend, against the emulator over a real pty."""

from __future__ import annotations

import numpy as np
import pytest

from hoapstack.hal.emulator.process import EmulatorProcess
from hoapstack.hal.exceptions import CommandError, LifecycleError
from hoapstack.hal.lifecycle import State
from hoapstack.hal.serial.backend import SerialBackend
from hoapstack.hal.types import SOLE_FORCE_ORDER, JointCommand

pytestmark = pytest.mark.timeout(60)


@pytest.fixture(scope="module")
def link(tmp_path_factory):
    with EmulatorProcess(tmp_path_factory.mktemp("contract") / "hoap2") as emu:
        yield str(emu.link)


@pytest.fixture
def backend(link, model, calibration):
    b = SerialBackend(model, port=link, calibration=calibration, deadline=1.0, device_deadline=5.0,
                     timeout=0.01)
    yield b
    b.close()


def _active(backend):
    backend.configure()
    backend.activate()
    return backend


def test_read_before_configure_raises(backend):
    """Reading an unconfigured serial backend is a lifecycle error."""
    with pytest.raises(LifecycleError, match="cannot read in state UNCONFIGURED"):
        backend.read()


def test_write_before_activate_raises(backend):
    """A configured but inactive serial backend refuses commands."""
    backend.configure()
    with pytest.raises(LifecycleError, match="cannot write in state INACTIVE"):
        backend.write(JointCommand(backend.read().q))


def test_frame_shapes_and_read_only(backend, model):
    """A frame over the wire has 21 joints, 8 sole forces, a 3-axis IMU, read-only arrays."""
    frame = _active(backend).read()
    assert frame.q.shape == frame.dq.shape == (len(model.joint_names),)
    assert frame.sole_forces.shape == (len(SOLE_FORCE_ORDER),)
    assert frame.gyro.shape == frame.accel.shape == (3,)
    with pytest.raises(ValueError):
        frame.q[0] = 1.0


def test_bad_commands_are_refused_without_a_fault(backend, model):
    """Wrong length and NaN commands are the caller's error: refused, the robot stays active."""
    q = _active(backend).read().q.copy()
    with pytest.raises(CommandError, match="21 values"):
        backend.write(JointCommand(np.zeros(20)))
    q[model.joint_index("l_knee")] = np.nan
    with pytest.raises(CommandError, match="l_knee"):
        backend.write(JointCommand(q))
    assert backend.state is State.ACTIVE


@pytest.mark.parametrize("joint", ["l_shoulder_roll", "r_hip_yaw", "waist"])
def test_commanded_joint_moves_in_model_order(backend, model, joint):
    """Commanding one joint by model index moves that joint, through wire order and signs."""
    _active(backend)
    q0 = backend.read().q.copy()
    i = model.joint_index(joint)
    step = 0.2 if q0[i] + 0.2 <= model.upper[i] else -0.2
    target = q0.copy()
    target[i] += step
    for _ in range(60):
        backend.write(JointCommand(target))
        backend.step()
    q = backend.read().q
    assert q[i] - q0[i] == pytest.approx(step, abs=1e-3)
    assert np.delete(np.abs(q - q0), i).max() < 1e-3
    for _ in range(60):  # put it back for the next test on this emulator
        backend.write(JointCommand(q0))
        backend.step()


def test_lifecycle_round_trip(backend):
    """configure -> activate -> deactivate -> activate -> close; close is idempotent."""
    with backend:
        backend.activate()
        backend.step()
        backend.deactivate()
        backend.activate()
        assert backend.state is State.ACTIVE
    assert backend.state is State.FINALIZED
    backend.close()
    with pytest.raises(LifecycleError):
        backend.read()


def test_time_stamps_advance_one_tick_per_step(backend):
    """Each step advances the frame stamp (the device clock) by one 1 ms tick."""
    _active(backend)
    t0 = backend.read().t
    hold = backend.hold_command()
    for _ in range(7):
        backend.write(hold)
        backend.step()
    assert backend.read().t - t0 == pytest.approx(7e-3, abs=1e-9)
