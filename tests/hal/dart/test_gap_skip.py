"""The fist-target gap is measured only as often as the fist can close it, which changes
nothing: a punch through its impact ends in the same state, bit for bit, as one that
measures the gap on every tick."""

from __future__ import annotations

import hoapstack.hal.dart.simulation as simulation
from hoapstack.hal.dart.backend import DartBackend
from hoapstack.hal.dart.targets.contact import FistContact
from hoapstack.wholebody.controller import Controller, ControllerConfig
from hoapstack.wholebody.punch import PunchParams

TICKS = 2400  # the impact is near 2.2 s


def punch(monkeypatch) -> tuple[str, float, int]:
    """State hash, ball speed and gap measurements of a punch."""
    calls = [0]
    gap = FistContact.gap

    def counted(self):
        calls[0] += 1
        return gap(self)

    monkeypatch.setattr(FistContact, "gap", counted)
    backend = DartBackend(physics_dt=0.0005)
    backend.configure()
    backend.activate()
    try:
        c = Controller(backend.model, ControllerConfig(punch=PunchParams()))
        for _ in range(TICKS):
            backend.write(c.tick(backend.read()))
            backend.step()
        return backend.state_hash(), float(backend.truth().ball_velocity[0]), calls[0]
    finally:
        backend.close()


def test_skipping_the_gap_changes_nothing(monkeypatch):
    skipped = punch(monkeypatch)
    with monkeypatch.context() as m:
        m.setattr(simulation, "MAX_CLOSING_PER_TICK", 1e9)  # measure it on every tick
        every = punch(m)
    assert skipped[0] == every[0]
    assert skipped[1] == every[1] > 0.2  # the ball was hit
    assert every[2] >= TICKS and skipped[2] < 0.5 * TICKS
