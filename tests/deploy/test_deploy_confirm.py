"""``hoapstack deploy --backend hoap2`` switches servos on only after a yes: no terminal and
no ``--yes`` refuses in one line; on a terminal a "n" keeps the servos off. Nothing starts
in either case (the device path exists but is no robot: reaching it would fail otherwise)."""

from __future__ import annotations

import os
import pty
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
LEARNED = ROOT / "examples" / "learned.npz"
pytestmark = [pytest.mark.timeout(60), pytest.mark.skipif(not LEARNED.is_file(),
                                                          reason="no examples/learned.npz")]


def _argv(port: Path) -> list[str]:
    return [sys.executable, "-m", "hoapstack.cli", "deploy", "--backend", "hoap2", "--port",
            str(port), "--policy", str(LEARNED), "--json"]


def _env() -> dict[str, str]:
    return dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p))


def test_no_terminal_and_no_yes_refuses_in_one_line(tmp_path):
    port = tmp_path / "tty"
    port.touch()
    out = subprocess.run(_argv(port), stdin=subprocess.DEVNULL, capture_output=True, text=True,
                         env=_env(), timeout=50)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "--yes" in lines[0] and "terminal" in lines[0], lines
    assert "robot[" not in out.stderr  # no node started


def test_missing_device_is_named(tmp_path):
    out = subprocess.run(_argv(tmp_path / "nothing") + ["--yes"], stdin=subprocess.DEVNULL,
                         capture_output=True, text=True, env=_env(), timeout=50)
    assert out.returncode == 2 and "does not exist" in out.stderr, out.stderr


def test_a_terminal_asks_and_no_keeps_the_servos_off(tmp_path):
    port = tmp_path / "tty"
    port.touch()
    master, slave = pty.openpty()
    proc = subprocess.Popen(_argv(port), stdin=slave, stdout=slave, stderr=slave, env=_env())
    os.close(slave)
    seen = b""
    try:
        deadline = time.monotonic() + 40
        while b"[y/N]" not in seen and time.monotonic() < deadline:
            try:
                seen += os.read(master, 1024)
            except OSError:
                break
        assert b"switch on the servos" in seen, seen
        os.write(master, b"n\n")
        assert proc.wait(20) == 2
        try:
            seen += os.read(master, 4096)
        except OSError:
            pass
        assert b"servos stay off" in seen and b"robot[" not in seen, seen
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
        os.close(master)
