"""A stance run prepares everything before its first tick and says so when that is slow."""

from __future__ import annotations

import logging
import subprocess
import sys
import threading

from hoapstack.runtime.controllers import ControllerOptions
from hoapstack.runtime.stance import run_stance, said_if_slow

STANCE = "hoapstack.runtime.stance"


class Progress:
    """A tqdm stand-in that records what the run asked of it."""

    def __init__(self):
        self.calls: list[tuple[str, int]] = []

    def reset(self):
        self.calls.append(("reset", 0))

    def update(self, n):
        self.calls.append(("update", n))


class Said(logging.Handler):
    """Sets an event at the first record it sees."""

    def __init__(self):
        super().__init__()
        self.event = threading.Event()

    def emit(self, record):
        self.event.set()


def test_progress_starts_at_the_first_tick():
    """The progress is reset once, after the set-up and before any tick is counted, then
    counts every tick: its rate is the loop's, not the set-up's."""
    progress = Progress()
    out = run_stance("mock", {}, "hold", ControllerOptions(duration=0.3), progress=progress)
    assert progress.calls[0] == ("reset", 0)
    assert [c for c, _ in progress.calls].count("reset") == 1
    assert sum(n for c, n in progress.calls if c == "update") == out["ticks"] == 300


def test_a_slow_set_up_is_said_and_its_end_too(caplog):
    """A block still running after the threshold logs what it does, then its duration."""
    caplog.set_level(logging.INFO, logger=STANCE)
    handler = Said()
    logging.getLogger(STANCE).addHandler(handler)
    try:
        with said_if_slow("compiling", after=0.0):
            assert handler.event.wait(30), "nothing said"
    finally:
        logging.getLogger(STANCE).removeHandler(handler)
    lines = [r.getMessage() for r in caplog.records if r.name == STANCE]
    assert lines[0] == "compiling ..." and lines[1].startswith("ready after ")


def test_a_quick_set_up_says_nothing(caplog):
    """A block that ends before the threshold logs nothing."""
    caplog.set_level(logging.INFO, logger=STANCE)
    with said_if_slow("compiling", after=3600):
        pass
    assert [r for r in caplog.records if r.name == STANCE] == []


def test_the_command_line_shows_the_runtime_progress_lines():
    """`hoapstack` prints the runtime's INFO lines on stderr (where `sim` writes its bar)."""
    code = ("import logging\n"
            "from hoapstack.cli import show_progress_lines\n"
            "show_progress_lines(); show_progress_lines()\n"
            "logging.getLogger('hoapstack.runtime.stance').info('compiling ...')\n"
            "logging.getLogger('hoapstack.hal').info('not a progress line')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stderr == "compiling ...\n"
