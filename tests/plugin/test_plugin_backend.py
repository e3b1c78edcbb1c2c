"""A backend from another installed package works in every command and in spawned workers.

The package (``tests/plugin``) is "installed" the way importlib.metadata sees an
installed package: its module and a ``.dist-info`` folder whose ``entry_points.txt``
declares ``testdart`` in the ``hoapstack.backends`` group, in a temporary folder put
on ``PYTHONPATH`` of the command (the spawned workers inherit it).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

PLUGIN = Path(__file__).parent
MARK_ENV = "HOAPSTACK_TESTBACKEND_MARK"


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """A folder holding the installed test package (module + dist-info with entry points)."""
    root = tmp_path_factory.mktemp("site")
    shutil.copytree(PLUGIN / "hoapstack_testbackend", root / "hoapstack_testbackend")
    info = root / "hoapstack_testbackend-0.1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: hoapstack-testbackend\n"
                                   "Version: 0.1.0\n")
    (info / "entry_points.txt").write_text('[hoapstack.backends]\n'
                                           'testdart = hoapstack_testbackend:TestBackend\n')
    return root


def hoapstack(site: Path, mark: Path, *args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(site), env.get("PYTHONPATH")) if p)
    env[MARK_ENV] = str(mark)
    return subprocess.run([sys.executable, "-m", "hoapstack.cli", *args], capture_output=True,
                          text=True, timeout=120, env=env)


def marks(mark: Path) -> set[int]:
    return {int(line) for line in mark.read_text().split()} if mark.exists() else set()


def test_sim_runs_the_installed_backend(site, tmp_path):
    """``sim --backend testdart`` builds the plugin's class and reports like DART."""
    mark = tmp_path / "mark"
    out = hoapstack(site, mark, "sim", "--backend", "testdart", "--duration", "0.2", "--json")
    assert out.returncode == 0, out.stderr[-2000:]
    report = json.loads(out.stdout)
    assert report["backend"] == "testdart" and report["fell"] is False
    assert report["torque_saturations"] is not None  # the DART capabilities are inherited
    assert len(marks(mark)) == 1


def test_an_option_the_backend_lacks_is_refused(site, tmp_path):
    """An option of another backend (--port of hoap2) is a one-line usage error naming both."""
    out = hoapstack(site, tmp_path / "mark", "sim", "--backend", "testdart", "--port", "/x",
                    "--duration", "0.1")
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "--port" in lines[0] and "'testdart'" in lines[0]
    assert not marks(tmp_path / "mark")


def test_train_builds_the_installed_backend_in_spawned_workers(site, tmp_path):
    """``train --backend testdart --workers 2``: the workers (other processes) built it."""
    mark = tmp_path / "mark"
    out = hoapstack(site, mark, "train", "--backend", "testdart", "--algo", "ac",
                    "--episodes", "2", "--workers", "2", "--out", str(tmp_path / "l.npz"),
                    "--json")
    assert out.returncode == 0, out.stderr[-2000:]
    assert json.loads(out.stdout)["episodes"] == 2
    pids = marks(mark)
    assert len(pids) >= 2  # two worker processes built the plugin's backend
    assert (tmp_path / "l.npz").is_file()


def test_eval_runs_on_the_installed_backend(site, tmp_path):
    """``eval --backend testdart`` is honoured: the plugin's backend runs the episodes."""
    mark = tmp_path / "mark"
    learned = Path(__file__).parents[2] / "examples" / "learned.npz"
    out = hoapstack(site, mark, "eval", "--policy", str(learned), "--backend", "testdart",
                    "--runs", "1", "--json")
    assert out.returncode == 0, out.stderr[-2000:]
    assert json.loads(out.stdout)["runs"] == 1
    assert marks(mark)
