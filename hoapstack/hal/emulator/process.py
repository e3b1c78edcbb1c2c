"""Run the emulator (``python -m hoapstack.hal.emulator``) as a child process (benchmarks, tests).

Example::

    with EmulatorProcess(tmp_path / "hoap2", plant="kinematic") as emu:
        backend = SerialBackend(model, port=str(emu.link))
        ...

The context manager starts the emulator, waits until its link appears (or the
child dies, which raises with the child's stderr), and on exit sends SIGTERM,
waits, and kills the child if it does not stop: it never leaves one behind.
"""

from __future__ import annotations

import ctypes
import os
import signal as _signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import IO

from hoapstack.hal.emulator.exceptions import EmulatorStartError


def _die_with_parent() -> None:
    """In the child: get SIGTERM when the parent dies (Linux), so no emulator is orphaned
    by a test run that was killed before its teardown."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, _signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


class EmulatorProcess:
    """An emulator child process (``python -m hoapstack.hal.emulator``).

    Args:
        link: the symlink path it creates.
        plant: "kinematic" or "dart".
        fault: a fault name of :mod:`hoapstack.hal.emulator.runner`, or None.
        extra: more command-line arguments.
        start_timeout: wait this long for the link [s].
    """

    def __init__(self, link: str | Path, plant: str = "kinematic", fault: str | None = None,
                 extra: list[str] | None = None, start_timeout: float = 60.0):
        self.link = Path(link)
        self.args = [sys.executable, "-m", "hoapstack.hal.emulator", "--link", str(self.link),
                     "--plant", plant, "--json"]
        if fault:
            self.args += ["--fault", fault]
        self.args += extra or []
        self.start_timeout = start_timeout
        self.proc: subprocess.Popen | None = None
        self._err: IO[str] | None = None
        self.stdout = self.stderr = ""

    def __enter__(self) -> EmulatorProcess:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def start(self) -> None:
        self._err = tempfile.TemporaryFile(mode="w+")
        self.proc = subprocess.Popen(self.args, stdout=subprocess.PIPE, stderr=self._err,
                                     text=True, start_new_session=True,
                                     preexec_fn=_die_with_parent)
        end = time.monotonic() + self.start_timeout
        while not self.link.exists():
            if self.proc.poll() is not None:
                self.stop()
                raise EmulatorStartError(f"emulator exited with {self.proc.returncode}: "
                                         f"{self.stderr.strip()[-2000:]}")
            if time.monotonic() > end:
                self.stop()
                raise EmulatorStartError(f"no link {self.link} after {self.start_timeout} s")
            time.sleep(0.02)

    def send_signal(self, sig: int = _signal.SIGTERM) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(sig)

    def stop(self, sig: int = _signal.SIGTERM, timeout: float = 10.0) -> int | None:
        """Stop the child (``sig``, then SIGKILL after ``timeout`` [s]); returns its exit code."""
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            out, _ = self.proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, _signal.SIGKILL)
            out, _ = self.proc.communicate()
        self.stdout = out or ""
        if self._err is not None:
            self._err.seek(0)
            self.stderr = self._err.read()
            self._err.close()
            self._err = None
        return self.proc.returncode
