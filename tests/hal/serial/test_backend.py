"""SerialBackend against the emulator in another process, over a real pseudo-terminal."""

from __future__ import annotations

import numpy as np
import pytest

from hoapstack.hal.emulator.process import EmulatorProcess
from hoapstack.hal.lifecycle import State
from hoapstack.hal.serial.backend import SerialBackend
from hoapstack.hal.types import Health, JointCommand
from hoapstack.hal.wire.protocol import Status
from hoapstack.model import Hoap2Model

pytestmark = pytest.mark.timeout(60)
# generous deadlines: these tests are about behaviour, not about surviving machine stalls
EASY = dict(deadline=1.0, device_deadline=5.0, timeout=0.01)


@pytest.fixture
def emulator(tmp_path):
    with EmulatorProcess(tmp_path / "hoap2", plant="kinematic") as emu:
        yield emu


@pytest.fixture
def backend(emulator, model, calibration):
    b = SerialBackend(model, port=str(emulator.link), calibration=calibration, **EASY)
    yield b
    b.close()


def test_configure_reads_the_crouched_robot(backend, model, crouched, calibration):
    """After the handshake the frame holds the crouched posture, m g on the soles and +g up."""
    backend.configure()
    assert backend.state is State.INACTIVE
    assert backend.device.device == "hoap2-emu"
    frame = backend.read()
    assert np.max(np.abs(frame.q - crouched)) <= calibration.resolution_rad
    assert frame.sole_forces.sum() == pytest.approx(model.total_mass * 9.81, rel=1e-3)
    assert np.linalg.norm(frame.accel) == pytest.approx(9.81, abs=0.01)
    assert frame.link["frames"] >= 2 and frame.link["crc_errors"] == 0


def test_targets_cross_the_wire_in_counts(backend, calibration, model):
    """A commanded motion comes back in the state reports to one encoder count."""
    backend.configure()
    backend.activate()
    assert backend.device_status & Status.SERVO_ON
    q0 = np.array(backend.read().q)
    j = model.joint_index("l_hip_roll")  # a joint with a reversed count direction
    sent = []
    for k in range(300):
        q = q0.copy()
        q[j] += 0.2 * np.sin(k * 0.01)
        sent.append(backend.write(JointCommand(q)).q_target)
        backend.step()
        measured = backend.read().q
        # the kinematic servo reaches each target within the tick it was sent in
        assert np.max(np.abs(measured - sent[-1])) <= calibration.resolution_rad
    assert backend.read().dq[j] == pytest.approx(0.2 * 0.01 / 0.001 * np.cos(2.99), rel=0.05)


def test_never_sends_a_target_outside_the_limits(backend, model, calibration):
    """Wild targets, even past a disabled base clamp, reach the device inside the limits."""
    backend.configure()
    backend.activate()
    for _ in range(200):
        backend.write(JointCommand(np.full(21, 10.0)))
        backend.step()
    q = backend.read().q
    tol = calibration.resolution_rad
    assert np.all(q <= model.upper + tol) and np.all(q >= model.lower - tol)
    assert np.any(q >= model.upper - tol)  # it did drive to the limits
    # a broken clamp upstream: the backend's check in counts still keeps the wire clean
    backend.clamp.apply = lambda command: command
    backend.write(JointCommand(np.full(21, -10.0)))
    backend.step()
    assert backend.count_clips == 21
    assert backend.device_faults == []  # the device never saw an out-of-range count
    q = backend.read().q
    assert np.all(q >= model.lower - tol)


def test_health_marks_stale_frames(backend):
    """A second read without a step is marked STALE; a stepped one is not."""
    backend.configure()
    backend.step()
    assert not backend.read().health & Health.STALE
    assert backend.read().health & Health.STALE


def test_deactivate_turns_the_servos_off(backend):
    """Deactivate sends SERVO off and the device confirms it in its status."""
    backend.configure()
    backend.activate()
    backend.step()
    backend.deactivate()
    assert not backend.device_status & Status.SERVO_ON
    with pytest.raises(Exception, match="cannot write in state INACTIVE"):
        backend.write(backend.hold_command())


def test_missing_port_is_a_clear_error(model):
    """Constructing without a port names the option to give."""
    with pytest.raises(Exception, match="needs a port"):
        SerialBackend(model)


def test_unopenable_port_is_a_clear_error(model, tmp_path):
    """A port that does not exist fails configure with its path in the message."""
    b = SerialBackend(model, port=str(tmp_path / "nothing"), **EASY)
    with pytest.raises(Exception, match="cannot open .*nothing"):
        b.configure()
    assert b.state is State.ERROR


def test_registry_builds_the_serial_backend(emulator):
    """``make_backend("hoap2", port=...)`` gives a working serial backend."""
    from hoapstack.hal.registry import make_backend

    b = make_backend("hoap2", Hoap2Model(), port=str(emulator.link), **EASY)
    try:
        b.configure()
        assert b.read().sole_forces.sum() > 60
    finally:
        b.close()


def test_pyserial_url_without_a_device_times_out_clearly(model):
    """A pyserial URL opens (loop:// echoes our own HELLO back); no VERSION comes: a clear error."""
    b = SerialBackend(model, port="loop://", handshake_timeout=0.05)
    with pytest.raises(Exception, match=r"loop://: no answer to HELLO after 3 tries of 50 ms"):
        b.configure()
    assert b.counters.timeouts == 3 and b.state is State.ERROR
    b.close()


def test_second_host_on_the_same_port_is_refused(backend, emulator, model):
    """While one backend holds the port, a second one cannot open it (exclusive lock)."""
    backend.configure()
    other = SerialBackend(model, port=str(emulator.link), **EASY)
    with pytest.raises(Exception, match="cannot open .*lock"):
        other.configure()
    other.close()
    backend.step()
    assert backend.state is State.INACTIVE and not backend.read().health & Health.STALE
