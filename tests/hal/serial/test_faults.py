"""SerialBackend on a bad link: corruption, drops, delays, link loss and reconnect, mismatches."""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest

from hoapstack.hal.emulator.process import EmulatorProcess
from hoapstack.hal.exceptions import HalError
from hoapstack.hal.lifecycle import State
from hoapstack.hal.serial.backend import SerialBackend
from hoapstack.hal.serial.handshake import CalibrationMismatch, JointSetMismatch, VersionMismatch
from hoapstack.hal.types import Health, JointCommand
from hoapstack.hal.wire.protocol import Status
from hoapstack.paths import default_calibration

pytestmark = pytest.mark.timeout(60)
EASY = dict(deadline=1.0, device_deadline=5.0, timeout=0.004)


def _run(backend, ticks: int, amplitude: float = 0.1, applied: list | None = None) -> list:
    """Drive a slow sine on every joint; returns the frames read (targets sent in ``applied``)."""
    q0 = np.array(backend.read().q)
    frames = []
    for k in range(ticks):
        frames.append(backend.read())
        sent = backend.write(JointCommand(q0 + amplitude * np.sin(k * 0.005)))
        if applied is not None:
            applied.append(sent.q_target)
        backend.step()
    return frames


def _emulator(tmp_path, fault=None, *extra):
    return EmulatorProcess(tmp_path / "hoap2", fault=fault, extra=list(extra))


def test_corrupted_answers_are_counted_and_survived(tmp_path, model, calibration):
    """With 20 % of answers damaged the loop stays active, tracks, and counts every kind."""
    with _emulator(tmp_path, "corrupt", "--fault-rate", "0.2", "--seed", "3") as emu:
        b = SerialBackend(model, port=str(emu.link), calibration=calibration, **EASY)
        with b:
            b.activate()
            frames = _run(b, 800)
            assert b.state is State.ACTIVE
            link = b.read().link
            applied = b.clamp.previous
            measured = b.read().q
        emu.stop()
    damaged = json.loads(emu.stdout)["corrupted"]
    # every damaged answer is rejected (a flip into a zero, or garbage with zeros, makes more
    # than one bad chunk of it, so at least as many rejections as damaged answers)
    assert damaged > 50
    assert link["crc_errors"] + link["framing_errors"] + link["overflows"] >= damaged
    assert link["resyncs"] == link["crc_errors"] + link["framing_errors"] + link["overflows"]
    assert link["timeouts"] > 20 and link["retries"] > 20
    assert sum(bool(f.health & Health.LINK_ERROR) for f in frames) > 20
    # a retry is answered again without a second plant tick: the robot is where it was sent
    assert np.max(np.abs(measured - applied)) <= calibration.resolution_rad


def test_dropped_answers_show_as_sequence_gaps(tmp_path, model, calibration):
    """Lost answers appear as sequence gaps and timeouts; retries recover every tick."""
    with _emulator(tmp_path, "drop", "--fault-rate", "0.1", "--seed", "4") as emu:
        with SerialBackend(model, port=str(emu.link), calibration=calibration, **EASY) as b:
            b.activate()
            frames = _run(b, 500)
            link = b.read().link
            assert b.state is State.ACTIVE
    assert link["seq_gaps"] > 20 and link["timeouts"] >= link["seq_gaps"] * 0.9
    assert link["crc_errors"] == 0
    assert sum(bool(f.health & Health.DROPPED) for f in frames) > 20
    assert sum(bool(f.health & Health.STALE) for f in frames) < 5  # retries got the answers


def test_late_answers_are_duplicates_not_double_ticks(tmp_path, model, calibration):
    """Answers held back past the timeout are retried; the late copies count as duplicates."""
    with _emulator(tmp_path, "delay", "--fault-rate", "0.05", "--fault-delay", "0.006") as emu:
        with SerialBackend(model, port=str(emu.link), calibration=calibration, **EASY) as b:
            b.activate()
            _run(b, 400)
            link = b.read().link
            measured, applied = b.read().q, b.clamp.previous
            assert b.state is State.ACTIVE
    assert link["timeouts"] > 5 and link["duplicates"] > 5
    assert np.max(np.abs(measured - applied)) <= calibration.resolution_rad


@pytest.mark.parametrize("on_loss", ["hold", "power_down"])
def test_link_loss_trips_the_watchdog_and_reconnects(tmp_path, model, calibration, on_loss):
    """Cable pulled: ERROR within 5 ms past the deadline, servos as configured; reconnect works."""
    # a deadline well above this shared machine's stalls, so only the pulled cable trips it
    with _emulator(tmp_path, "disconnect", "--fault-after", "300",
                   "--fault-duration", "0.5") as emu:
        b = SerialBackend(model, port=str(emu.link), calibration=calibration, deadline=0.1,
                         timeout=0.004, device_deadline=0.15, on_loss=on_loss)
        try:
            b.configure()
            b.activate()
            applied: list = []
            with pytest.raises(HalError, match=r"no valid STATE for [\d.]+ ms "
                                               r"\(watchdog deadline 100.0 ms\)"):
                _run(b, 2000, applied=applied)
            assert b.state is State.ERROR
            assert b.read().health & Health.FAULT
            assert 0 <= b.watchdog_late < 0.005  # the backend's own measure of its reaction
            # tripped by the pulled cable (after command 300), not before; the ticks after it
            # ran on stale data, each after three 4 ms waits, until the 100 ms deadline
            assert 295 <= b.ticks <= 300 + 0.1 / (3 * 0.004) + 1
            b.reconnect(attempts=60, wait=0.05)
            assert b.state is State.INACTIVE and b.counters.reconnects == 1
            status, q = b.device_status, b.read().q
            if on_loss == "hold":  # the device held the last target it got through the loss
                assert status & Status.HOLDING and status & Status.SERVO_ON
                # some of the last targets were sent into the pulled cable: the robot holds
                # the last one that reached it (the sine moves more than a count per tick)
                err = min(np.max(np.abs(q - t)) for t in applied[-15:])
                assert err <= calibration.resolution_rad
            else:
                assert status & Status.POWERED_DOWN and not status & Status.SERVO_ON
            b.activate()
            _run(b, 200)
            assert b.state is State.ACTIVE and not b.device_status & Status.HOLDING
        finally:
            b.close()


def _calibration_file(tmp_path, edit) -> str:
    text = default_calibration().read_text()
    data = tomllib.loads(text)
    text = edit(text, data)
    path = tmp_path / "device_calibration.toml"
    path.write_text(text)
    return str(path)


def test_calibration_mismatch_is_refused(tmp_path, model, calibration):
    """A device zeroed differently (one offset) is refused, naming both calibrations."""
    path = _calibration_file(tmp_path, lambda t, d: t.replace(
        "r_knee = { sign = 1, offset_counts = 0 }", "r_knee = { sign = 1, offset_counts = 12 }"))
    with _emulator(tmp_path, None, "--calibration", path) as emu:
        b = SerialBackend(model, port=str(emu.link), calibration=calibration, **EASY)
        with pytest.raises(CalibrationMismatch, match="calibration mismatch: device calibration "
                                                      "hash [0-9a-f]{16}, host's .*calibration"):
            b.configure()
        assert b.state is State.ERROR
        with pytest.raises(HalError, match="cannot activate in state ERROR"):
            b.activate()
        b.close()


def test_joint_set_mismatch_is_refused(tmp_path, model, calibration):
    """A device with another wire order of joints is refused before any target is sent."""
    path = _calibration_file(tmp_path, lambda t, d: t.replace(
        '"r_hip_yaw", "r_hip_roll"', '"r_hip_roll", "r_hip_yaw"'))
    with _emulator(tmp_path, None, "--calibration", path) as emu:
        b = SerialBackend(model, port=str(emu.link), calibration=calibration, **EASY)
        with pytest.raises(JointSetMismatch, match="joint set mismatch: device 'hoap2-emu' "
                                                   "reports 21 joints"):
            b.configure()
        b.close()


def test_protocol_version_mismatch_is_refused(tmp_path, model, calibration):
    """A device speaking protocol version 2 is refused with both versions named."""
    with _emulator(tmp_path, None, "--protocol-version", "2") as emu:
        b = SerialBackend(model, port=str(emu.link), calibration=calibration, **EASY)
        with pytest.raises(VersionMismatch, match="device speaks version 2, this host speaks "
                                                  "version 1"):
            b.configure()
        assert b.state is State.ERROR
        b.close()


def test_estop_powers_down_and_must_be_released(tmp_path, model, calibration):
    """E-stop: the device gets its ESTOP frame (servos off, the ESTOP bit reported), the host
    holds the last targets whatever it is asked to write, deactivates cleanly; activation is
    refused until the stop is released, then control resumes."""
    with _emulator(tmp_path) as emu:
        with SerialBackend(model, port=str(emu.link), calibration=calibration, **EASY) as b:
            b.activate()
            _run(b, 50)
            held = np.array(b.clamp.previous)
            assert b.estop("test") is True and b.estop("again") is False
            assert b.state is State.ACTIVE and b.estopped == "test"
            sent = b.write(JointCommand(held + 0.05))
            b.step()
            assert np.array_equal(sent.q_target, held)
            assert b.read().health & Health.ESTOP
            assert not b.device_status & Status.SERVO_ON and b.device_status & Status.ESTOP
            b.deactivate()
            with pytest.raises(HalError, match="e-stop engaged: release it"):
                b.activate()
            b.reconnect()
            b.release_estop()
            b.activate()
            _run(b, 50)
            assert b.state is State.ACTIVE and not b.read().health & Health.ESTOP
            assert b.estopped is None
        emu.stop()
    device = json.loads(emu.stdout)
    assert len(device["estop_times"]) == 1  # the one engaging frame (the release is not one)