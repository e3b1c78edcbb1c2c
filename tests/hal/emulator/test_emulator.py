"""The device emulator: its firmware state machine, the kinematic plant, the pty process."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import numpy as np
import pytest

from hoapstack.hal.emulator.firmware import Firmware
from hoapstack.hal.emulator.plants import KinematicPlant
from hoapstack.hal.emulator.process import EmulatorProcess
from hoapstack.hal.wire import protocol as P

pytestmark = pytest.mark.timeout(60)


@pytest.fixture
def device(model, calibration, crouched):
    d = Firmware(KinematicPlant(model, crouched), model, calibration)
    assert isinstance(d.handle(0, P.Hello(), 0.0)[0], P.Version)
    return d


def _state(replies) -> P.StateReport:
    return next(r for r in replies if isinstance(r, P.StateReport))


def test_target_before_servo_on_is_refused(device, calibration):
    """A TARGET with the servos off gets FAULT BAD_STATE and moves nothing."""
    before = device.plant.q.copy()
    replies = device.handle(1, P.Target(tuple(calibration.to_counts(before + 0.05))), 0.0)
    assert replies[0] == P.Fault(P.FaultCode.BAD_STATE)
    assert np.array_equal(device.plant.q, before)


def test_out_of_limit_target_is_refused_and_reported(device, model, calibration):
    """A count past a joint limit is not applied; FAULT LIMIT names its wire slot and value."""
    device.handle(1, P.Servo(True, 100), 0.0)
    q = device.plant.q.copy()
    counts = calibration.to_counts(q)
    slot = calibration.wire_order.index("r_knee")
    counts[slot] = calibration.to_counts(model.upper)[slot] + 5
    replies = device.handle(2, P.Target(tuple(int(c) for c in counts)), 0.001)
    assert replies[0] == P.Fault(P.FaultCode.LIMIT, slot, int(counts[slot]))
    assert _state(replies).status & P.Status.LIMIT
    assert np.allclose(device.plant.q, q)


def test_retry_is_answered_without_a_second_tick(device, calibration):
    """A repeated seq gets the same answer again and the plant does not tick twice."""
    device.handle(1, P.Servo(True, 100), 0.0)
    counts = tuple(int(c) for c in calibration.to_counts(device.plant.q + 0.004))
    first = device.handle(2, P.Target(counts), 0.001)
    ticks = device.ticks
    again = device.handle(2, P.Target(counts), 0.002)
    assert again == first and device.ticks == ticks


def test_device_watchdog_latches_hold(device, calibration):
    """No command past the deadline latches HOLDING; targets are refused until SERVO on."""
    device.handle(1, P.Servo(True, 20, P.OnLoss.HOLD), 0.0)
    assert device.check_watchdog(0.010) == []
    assert device.check_watchdog(0.021) == [P.Fault(P.FaultCode.WATCHDOG)]
    counts = tuple(int(c) for c in calibration.to_counts(device.plant.q + 0.004))
    replies = device.handle(2, P.Target(counts), 0.03)
    assert replies[0] == P.Fault(P.FaultCode.BAD_STATE)
    assert _state(replies).status & P.Status.HOLDING
    state = _state(device.handle(3, P.Servo(True, 20), 0.031))
    assert state.status & P.Status.SERVO_ON and not state.status & P.Status.HOLDING


def test_estop_blocks_servo_on(device):
    """While the e-stop is engaged the servos stay off; releasing it allows SERVO on."""
    device.handle(1, P.Servo(True, 100), 0.0)
    assert _state(device.handle(2, P.Estop(True), 0.0)).status & P.Status.ESTOP
    replies = device.handle(3, P.Servo(True, 100), 0.0)
    assert replies[0] == P.Fault(P.FaultCode.ESTOP) and not device.servo_on
    device.handle(4, P.Estop(False), 0.0)
    assert _state(device.handle(5, P.Servo(True, 100), 0.0)).status & P.Status.SERVO_ON


def test_kinematic_soles_carry_the_weight_at_the_com(model, crouched):
    """The plant's sole forces sum to m g and their centre of pressure is the CoM projection."""
    plant = KinematicPlant(model, crouched)
    r = plant.reading()
    base = model.standing_base(crouched)
    pts = np.array([model.frame_position(s, crouched, base)[:2] for s in model.sensor_frames()])
    assert r.forces.sum() == pytest.approx(model.total_mass * 9.81)
    cop = (r.forces[:, None] * pts).sum(axis=0) / r.forces.sum()
    assert np.allclose(cop, model.com(crouched, base)[:2], atol=1e-9)


def test_kinematic_servo_respects_velocity_limits(model, crouched):
    """A far target is approached at most at the joint velocity limit per tick."""
    plant = KinematicPlant(model, crouched)
    plant.servo(True)
    before = plant.q.copy()
    plant.tick(model.upper)
    assert np.all(np.abs(plant.q - before) <= model.velocity_limit * 0.001 + 1e-12)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_stops_cleanly_and_removes_the_link(tmp_path, sig):
    """SIGTERM or SIGINT: exit code 0, the link is gone, the JSON summary is printed."""
    emu = EmulatorProcess(tmp_path / "hoap2")
    emu.start()
    try:
        assert os.path.realpath(emu.link).startswith("/dev/pts/")
        assert emu.stop(sig) == 0
    finally:
        emu.stop(signal.SIGKILL)
    assert not emu.link.exists() and not os.path.lexists(emu.link)
    summary = json.loads(emu.stdout)
    assert summary["commands"] == 0 and "link" in summary


def test_link_path_that_is_a_file_is_refused(tmp_path):
    """An existing regular file at --link is never replaced: one-line error, exit 1."""
    path = tmp_path / "taken"
    path.write_text("keep me")
    proc = subprocess.run([sys.executable, "-m", "hoapstack.cli", "emulate", "--link", str(path),
                           "--max-seconds", "1"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1
    assert "exists and is not a symlink" in proc.stderr and path.read_text() == "keep me"
    assert "Traceback" not in proc.stderr


def test_link_in_a_missing_directory_is_refused(tmp_path, capsys):
    """A --link whose directory does not exist: one line naming the directory, exit 1."""
    from hoapstack.hal.emulator.__main__ import main

    assert main(["--link", str(tmp_path / "no" / "hoap2"), "--max-seconds", "1"]) == 1
    err = capsys.readouterr().err
    assert err.strip() == f"error: cannot create link {tmp_path / 'no' / 'hoap2'}: directory " \
                          f"{tmp_path / 'no'} does not exist"
