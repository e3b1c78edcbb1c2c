"""Shared fixtures. No tests/__init__.py on purpose: dartpy installs a package named `tests`.

Before the first test, the numba kernels are compiled when their on-disk cache is missing or
older than their source (a fresh clone, an edited kernel): on 2 cores that takes a minute or
more, which inside a test or a fixture would count against that test's timeout, so that a
file run alone on a cold cache timed out while the whole suite passed (earlier folders had
warmed the cache). Here it runs after collection, outside every test's timeout, once; later
tests and the processes they start load the kernels from the cache.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from hoapstack.calibration import load_calibration
from hoapstack.model import Hoap2Model

PACKAGE = Path(__file__).resolve().parents[1] / "hoapstack"


def stale_kernel_sources() -> list[Path]:
    """The package's sources with cached numba kernels whose cache index is missing or
    older than the source (numba recompiles those on their first call)."""
    stale = []
    for source in sorted(PACKAGE.rglob("*.py")):
        if "cache=True" not in source.read_text():
            continue
        indexes = list((source.parent / "__pycache__").glob(f"{source.stem}.*.nbi"))
        mtime = source.stat().st_mtime
        if not indexes or any(i.stat().st_mtime < mtime for i in indexes):
            stale.append(source)
    return stale


def compile_kernels() -> None:
    """Compile (or load) every cached kernel: a DART robot under the whole-body controller
    with its punch for a few ticks (the HAL's, the servo's and the controller's kernels for
    the very types a run passes them), and the IMU model that the emulator uses."""
    from hoapstack.hal.registry import make_backend
    from hoapstack.hal.sensor_models import warm_up_imu
    from hoapstack.runtime.controllers import ControllerOptions, make_controller
    from hoapstack.runtime.loop import run_loop

    warm_up_imu()
    with make_backend("dart") as robot:
        robot.activate()
        law = make_controller("wholebody", robot, ControllerOptions(duration=0.01, punch=True))
        run_loop(robot, law, 0.01)


def pytest_collection_finish(session: pytest.Session) -> None:
    if not session.items or session.config.option.collectonly:
        return
    stale = stale_kernel_sources()
    if not stale:
        return
    say = session.config.pluginmanager.get_plugin("terminalreporter")
    names = ", ".join(str(s.relative_to(PACKAGE.parent)) for s in stale)
    if say is not None:
        say.write_line(f"compiling the numba kernels of {len(stale)} files before the first "
                       f"test ({names}); a minute or more on 2 cores")
    start = time.perf_counter()
    compile_kernels()
    if say is not None:
        say.write_line(f"kernels compiled in {time.perf_counter() - start:.0f} s")


@pytest.fixture(scope="session")
def model() -> Hoap2Model:
    return Hoap2Model()


@pytest.fixture(scope="session")
def calibration(model):
    return load_calibration(model.joint_names)


@pytest.fixture(scope="session")
def crouched(calibration):
    return calibration.posture("crouched")
