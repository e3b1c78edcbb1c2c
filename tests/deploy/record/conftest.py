"""A recorded DART run shared by the recording tests, and helpers, as fixtures.

The run: the whole-body controller (``hoapstack.runtime`` scenario, through the
controller table) on the lock-stepped DART backend, recorded in the default mode, with the
lower-rate channels a robot node would add (state at 50 Hz, commands with receipts,
status, events).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest

from hoapstack.deploy.messages import ComVelocityCommand, Event, RobotState, Status
from hoapstack.deploy.record import channels as ch
from hoapstack.deploy.record.layout import wholebody_internals
from hoapstack.deploy.record.recorder import Recorder, RecorderConfig
from hoapstack.deploy.record.sink import SinkConfig
from hoapstack.hal.registry import make_backend
from hoapstack.runtime.controllers import ControllerOptions, make_controller

TICKS = 2500


@dataclass
class RecordedRun:
    path: Path
    ticks: int
    stats: dict
    frames: dict        # tick -> the SensorFrame the controller saw
    applied: dict       # tick -> the JointCommand the backend applied
    states: int
    commands: int


def record_run(path: Path, ticks: int = TICKS, mode: str = "feeder") -> RecordedRun:
    backend = make_backend("dart")
    backend.configure()
    backend.activate()
    run = make_controller("wholebody", backend, ControllerOptions(duration=ticks / 1000))
    config = RecorderConfig(mode=mode, sink=SinkConfig(chunk_seconds=0.5))
    rec = Recorder(path, backend.model, config, configuration={"controller": "wholebody",
                                                              "ticks": ticks})
    frames, applied, states, commands = {}, {}, 0, 0
    try:
        rec.start()
        frame = backend.read()
        for k in range(ticks):
            sent = run(frame)
            out = backend.write(sent)
            rec.tick(frame, sent, out, wholebody_internals(run.controller))
            if k % 500 == 7:
                frames[k], applied[k] = frame, out
            if k % 20 == 0:
                s = run.controller.state
                rec.record(ch.STATE, RobotState("hoap2", states, frame.t, frame.t, k,
                                                tuple(s.com), tuple(s.com_velocity),
                                                tuple(s.zmp), tuple(frame.q), 0, 2, 1),
                           frame.t)
                states += 1
            if k % 50 == 25:
                cmd = ComVelocityCommand("hoap2", commands, frame.t - 0.003, 0.0, 0.001, k, frame.t)
                rec.command(cmd.encode(), cmd, frame.t)
                commands += 1
            if k == 1000:
                rec.record(ch.STATUS, Status("hoap2", 0, frame.t, 2, 1, 1000.0, 0, 0, 0, 0,
                                             0, 0, 0), frame.t)
                rec.event(Event("hoap2", 0, frame.t, 20, "test", "halfway"), frame.t)
            backend.step()
            frame = backend.read()
            rec.wait_for_writer()  # lock-stepped: no tick drops because the machine is loaded
    finally:
        stats = rec.close()
        backend.close()
    return RecordedRun(path, ticks, stats, frames, applied, states, commands)


@pytest.fixture(scope="session")
def recorded(tmp_path_factory) -> RecordedRun:
    """A few seconds of the whole-body controller on DART, recorded (default mode)."""
    return record_run(tmp_path_factory.mktemp("rec") / "run.mcap")


@pytest.fixture(scope="session")
def mock_ticks():
    """Factory of (frame, command, applied) tuples from the mock backend, t = k ms."""
    def make(n: int):
        backend = make_backend("mock")
        backend.configure()
        backend.activate()
        out = []
        try:
            cmd = backend.hold_command()
            for _ in range(n):
                frame = backend.read()
                out.append((frame, cmd, backend.write(cmd)))
                backend.step()
        finally:
            backend.close()
        return out

    return make
