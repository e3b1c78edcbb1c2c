"""The one tick loop's hooks: called in order, a reference hook reaches the controller, a
``before_tick`` hook ends the run before the next tick reads, and nothing is patched."""

from __future__ import annotations

import numpy as np
import pytest

from hoapstack.hal.registry import make_backend
from hoapstack.runtime.loop import Control, Hook, StopLoop, Tick, TickLoop
from hoapstack.runtime.sequence import RobotSequence, SequenceConfig
from hoapstack.wholebody.controller import Controller
from hoapstack.wholebody.references import ComReference

pytestmark = pytest.mark.timeout(300)


class Log(Hook):
    def __init__(self, name: str, seen: list):
        self.name, self.seen = name, seen

    def after_tick(self, tick: Tick) -> None:
        self.seen.append((self.name, tick.index, tick.control.kind if tick.control else None))


class HoldInstead(Hook):
    """A stand-in governor: every velocity reference becomes a hold where the CoM was
    when the first one came."""

    def __init__(self):
        self.clipped = 0
        self.at: np.ndarray | None = None

    def reference(self, frame, ref):
        if ref is None or ref.mode != "velocity":
            return ref
        self.clipped += 1
        return ComReference.hold(self.at)


class StopAt(Hook):
    def __init__(self, k: int):
        self.k = k

    def before_tick(self, k: int) -> None:
        if k == self.k:
            raise StopLoop("estop")


@pytest.fixture
def mock():
    backend = make_backend("mock")
    backend.configure()
    backend.activate()
    yield backend
    backend.close()


def _run(mock, hooks, ticks: int, v: float = 0.05) -> Controller:
    """The controller on the mock robot, CoM velocity ``v`` along psi after 20 ticks."""
    controller = Controller(mock.model)
    loop = TickLoop(mock, hooks)
    for k in range(ticks):
        loop.between()
        frame = loop.read()
        ref = ComReference.along_psi(v) if k >= 20 else None
        step = loop.control(controller, frame, ref)
        loop.write(frame, step.command, step)
    return controller


def test_hooks_run_in_order_and_see_how_the_controller_ran(mock):
    seen: list = []
    _run(mock, [Log("a", seen), Log("b", seen)], 3)
    assert seen == [("a", 0, Control.FIRST_MEASURED), ("b", 0, Control.FIRST_MEASURED),
                    ("a", 1, Control.TICK), ("b", 1, Control.TICK),
                    ("a", 2, Control.TICK), ("b", 2, Control.TICK)]


def test_a_reference_hook_decides_what_the_controller_tracks(mock):
    """Commanded 0.05 m/s for 0.5 s the CoM moves about 25 mm; through the stand-in
    governor (a hold) it stays within a millimetre of where it was."""
    free = _run(mock, [], 520)
    moved = float(np.linalg.norm(free.state.com[:2] - free.com_origin[:2]))
    assert moved > 0.015
    other = make_backend("mock")
    other.configure()
    other.activate()
    try:
        governor = HoldInstead()
        governed = Controller(other.model)
        loop = TickLoop(other, [governor])
        for k in range(520):
            frame = loop.read()
            if k == 20:
                governor.at = np.array(governed.state.com[:2])
            ref = ComReference.along_psi(0.05) if k >= 20 else None
            step = loop.control(governed, frame, ref)
            loop.write(frame, step.command, step)
    finally:
        other.close()
    assert governor.clipped == 500
    assert governor.at is not None
    assert float(np.linalg.norm(governed.state.com[:2] - governor.at)) < 1e-3


def test_a_before_tick_hook_ends_the_run_before_the_tick_reads(mock):
    ticks0 = mock.ticks
    with pytest.raises(StopLoop) as stop:
        _run(mock, [StopAt(30)], 100)
    assert stop.value.reason == "estop"
    assert mock.ticks - ticks0 == 30  # ticks 0..29 stepped, 30 never read


def test_the_sequence_passes_its_events_and_ticks_to_the_hooks(mock):
    events, seen = [], []

    class Events(Hook):
        def on_event(self, event) -> None:
            events.append(event.name)

    seq = RobotSequence(mock, SequenceConfig(ramp_time=0.2, settle_time=0.05),
                        hooks=[Events(), Log("log", seen)])
    seq.begin()
    while seq.phase != "hold":
        seq.tick()
    seq.tick()
    assert events == ["ramp", "settle", "handover"]
    kinds = [kind for _, _, kind in seen]
    assert kinds.count(Control.TAKE_OVER) == 1 and kinds[-1] == Control.TICK
    assert kinds[0] is None  # the ramp: the controller did not run
    assert len(seen) == seq.ticks == seq.loop.ticks


def test_nothing_in_hoapstack_patches_a_method_onto_a_live_object():
    """The pattern the loop's hooks replaced: ``obj.method = ...`` on a backend, controller,
    inbox or publisher (the bench's stage timer is the one known exception)."""
    import re
    from pathlib import Path

    import hoapstack

    # obj.method = ... (an object's own constructor setting self.name is not a patch)
    pattern = re.compile(r"^\s*(?!self\.\w+\s*=)[\w.]+\.(write|step|tick|read|before_start|"
                         r"on_command\w*|"
                         r"on_estop\w*|_state_pub|_event_pub|on_status)\s*=[^=]")
    root = Path(hoapstack.__file__).parent
    found = [f"{p.relative_to(root)}:{i}" for p in root.rglob("*.py")
             for i, line in enumerate(p.read_text().splitlines(), 1) if pattern.search(line)]
    assert not found, found
