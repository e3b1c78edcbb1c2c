"""Static checks that are part of the test run: lint, layers, types, and module sizes.

Each tool is a dev dependency (``pip install -e ".[dev]"``), so a missing one is a failed
install, not a reason to skip.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "hoapstack"
MAX_LINES = 400  # a module past this is split (STYLE.md)
MAX_MODULES = 12  # a folder past about this many modules is split into subpackages
# ... unless the folder's concept is a list whose length is not ours to choose: splitting it
# by a counter would put unrelated modules together (issue 24: guards by intent)
ONE_CONCEPT_FOLDERS = {
    "hoapstack/commands": "one module per hoapstack subcommand (cli.SUBCOMMANDS)",
}


def _run(tool: str, *args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    exe = shutil.which(tool, path=str(Path(sys.executable).parent)) or shutil.which(tool)
    assert exe is not None, f"{tool} is not installed: pip install -e '.[dev]'"
    return subprocess.run([exe, *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout)


def test_ruff_finds_nothing():
    """`ruff check .` reports no problem."""
    out = _run("ruff", "check", "--no-cache", ".")
    assert out.returncode == 0, out.stdout[-3000:]


def test_layers_hold():
    """import-linter: each module imports only from the layers below it (pyproject.toml)."""
    out = _run("lint-imports", "--no-cache")
    assert out.returncode == 0, out.stdout[-4000:]


@pytest.mark.timeout(600)
def test_mypy_finds_nothing():
    """mypy on the package (configured in pyproject.toml) reports no error."""
    out = _run("mypy", "--no-incremental", timeout=600)
    assert out.returncode == 0, out.stdout[-4000:]


def test_modules_stay_small():
    """No module over 400 lines, no folder with more than about 12 modules."""
    long = [f"{p.relative_to(ROOT)} ({n} lines)" for p in PACKAGE.rglob("*.py")
            if (n := len(p.read_text().splitlines())) > MAX_LINES]
    assert not long, "split these modules: " + ", ".join(long)
    crowded = []
    for folder in [PACKAGE, *[d for d in PACKAGE.rglob("*") if d.is_dir()]]:
        modules = [p for p in folder.glob("*.py") if p.name not in ("__init__.py", "__main__.py")]
        if len(modules) > MAX_MODULES and str(folder.relative_to(ROOT)) not in ONE_CONCEPT_FOLDERS:
            crowded.append(f"{folder.relative_to(ROOT)} ({len(modules)} modules)")
    assert not crowded, "split these folders: " + ", ".join(crowded)


def test_package_ships_type_information():
    """A py.typed marker tells type checkers that hoapstack is typed (PEP 561)."""
    assert (PACKAGE / "py.typed").is_file()
