"""Shared strategies and helpers of the deployment tests, as fixtures.

(Fixtures, not imports: the tests run in importlib mode, where conftest is no module.)
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest
from hypothesis import strategies as st

from hoapstack.deploy.messages import (
    LEVELS,
    ComVelocityCommand,
    EStop,
    EStopAck,
    Event,
    RobotState,
    Status,
)

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(autouse=True)
def _in_tmp_path(tmp_path, monkeypatch):
    """Every deploy test runs in its own ``tmp_path``: what a node writes by default into
    the working directory (``runs/<UTC>-<id>.mcap``, ``hoapstack deploy --record``'s
    default) lands there, never in the checkout. Child processes still import this
    checkout's hoapstack (it leads PYTHONPATH), not whatever the new cwd would give."""
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(
        p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p))
    monkeypatch.chdir(tmp_path)


finite = st.floats(allow_nan=False, allow_infinity=False)
robot_ids = st.from_regex(r"[a-z0-9_-]{1,32}", fullmatch=True)
u8, u32, u64 = (st.integers(0, 2 ** b - 1) for b in (8, 32, 64))
text = st.text(st.characters(exclude_categories=("Cs",), exclude_characters="\x00"), max_size=40)


def vec(n: int):
    return st.tuples(*[finite] * n)


def _header():
    return {"robot_id": robot_ids, "seq": u64, "stamp": finite}


MESSAGES = {
    RobotState: st.builds(RobotState, **_header(), t=finite, tick=u64, com=vec(3),
                          com_velocity=vec(3), zmp=vec(2), q=vec(21), health=u32,
                          lifecycle=st.integers(0, 4), mode=st.integers(0, 2)),
    ComVelocityCommand: st.builds(ComVelocityCommand, **_header(), velocity=finite,
                                  decision_time=finite, observed_tick=u64, observed_t=finite),
    EStop: st.builds(EStop, **_header(), source=text, reason=text),
    EStopAck: st.builds(EStopAck, **_header(), estop_seq=u64, estop_source=text,
                        received_tick=u64, held_tick=u64, t=finite,
                        held_by=st.integers(0, 2)),
    Status: st.builds(Status, **_header(), lifecycle=st.integers(0, 4), mode=st.integers(0, 2),
                      tick_rate=finite, overruns=u64, health=u32, link_frames=u64,
                      link_errors=u64, link_timeouts=u64, commands_rejected=u64,
                      commands_stale=u64),
    Event: st.builds(Event, **_header(), level=st.sampled_from(sorted(LEVELS.values())),
                     source=text, text=text),
}
"""A hypothesis strategy per message type (all field values valid)."""


@pytest.fixture(scope="session")
def strategies():
    """Message type -> hypothesis strategy of valid messages of that type."""
    return MESSAGES


@pytest.fixture(scope="session")
def command():
    """Factory of valid commands for robot ``hoap2`` (arguments override)."""
    def make(velocity: float = 0.1, robot_id: str = "hoap2", seq: int = 1) -> ComVelocityCommand:
        return ComVelocityCommand(robot_id, seq, 12.5, velocity, 0.002, 1250, 12.49)

    return make


@pytest.fixture(scope="session")
def reap():
    """``reap(procs)``: kill every process still running and collect its pipes (teardown)."""

    def stop(procs: list[subprocess.Popen]) -> None:
        for p in procs:
            if p.poll() is None:
                p.kill()
            try:
                p.communicate(timeout=10)
            except (ValueError, subprocess.TimeoutExpired):
                pass

    return stop
