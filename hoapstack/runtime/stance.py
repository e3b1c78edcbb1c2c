"""One stance run, as ``hoapstack sim`` does it: build, activate, control, report.

Example::

    from hoapstack.runtime.controllers import ControllerOptions
    from hoapstack.runtime.stance import run_stance
    report = run_stance("dart", {"plant_error": "tip_mass_x2"}, "hold",
                        ControllerOptions(duration=2.0))
    print(report["fell"], report["com_drift_m"])

The report holds the :class:`~hoapstack.runtime.loop.RunResult` fields, its real-time
factor, the backend's counts (:func:`~hoapstack.runtime.loop.backend_counts`) and,
for the whole-body controller, its metrics; every backend reports the same keys.

Everything slow happens before the first tick: the backend's world, the compiled kernels
of the HAL and of the controller (loaded from numba's cache, or compiled on a cold cache:
a minute or more on 2 cores), the recorder. When that takes more than a second, one
progress line says so through :mod:`logging` (the ``hoapstack`` command shows the
runtime's INFO lines on stderr), and the loop then runs at full speed from its first tick.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager
from dataclasses import asdict
from pathlib import Path
from typing import Any

from hoapstack.hal.exceptions import HalError
from hoapstack.hal.registry import make_backend
from hoapstack.runtime.controllers import ControllerOptions, make_controller
from hoapstack.runtime.loop import Hook, backend_counts, run_loop
from hoapstack.runtime.scenario import WholeBodyRun

logger = logging.getLogger(__name__)
SLOW_SETUP_S = 1.0  # a set-up longer than this is said, so that a cold start does not look hung


@contextlib.contextmanager
def said_if_slow(what: str, after: float = SLOW_SETUP_S) -> Iterator[None]:
    """Log ``what`` (INFO) once if the block is still running ``after`` [s] after it began,
    and then how long it took; a quick block logs nothing."""
    said = threading.Event()

    def say() -> None:
        logger.info("%s ...", what)
        said.set()

    timer = threading.Timer(after, say)
    timer.daemon = True
    start = time.perf_counter()
    timer.start()
    try:
        yield
    finally:
        timer.cancel()
        timer.join()  # a line being said is finished before the block's end is judged
        if said.is_set():
            logger.info("ready after %.1f s", time.perf_counter() - start)


def run_stance(backend: str, backend_options: dict[str, Any], controller: str,
               options: ControllerOptions, log: str | Path | None = None,
               progress: Any = None,
               record: Callable[[Any, Any], AbstractContextManager[Hook]] | None = None
               ) -> dict[str, Any]:
    """Run ``controller`` on a new ``backend`` for ``options.duration`` [s].

    Args:
        backend: a registered backend name.
        backend_options: its config fields.
        controller: a :data:`~hoapstack.runtime.controllers.CONTROLLERS` name.
        options: what the controller is asked to do.
        log: write the run log (.npz) here; only a controller that keeps one (wholebody).
        progress: optional tqdm-like object, reset when the first tick starts, then
            updated in ticks.
        record: the recorder: called with the active backend and the control law before
            the first tick, its context held around the loop and the :class:`Hook` it
            gives passed to the loop (``hoapstack sim --record``; the runtime does not
            import the recorder, which is in deploy).

    Returns:
        The report (see the module docstring); ``error`` is the backend's error reason.
    """
    robot = make_backend(backend, **backend_options)
    with contextlib.ExitStack() as running:
        with said_if_slow(f"{backend}: building the robot and loading the compiled kernels "
                          "(a cold numba cache compiles them: a minute or more)"):
            running.enter_context(robot)
            robot.activate()
            law = make_controller(controller, robot, options)
            if log and not isinstance(law, WholeBodyRun):
                raise HalError(f"--log needs --controller wholebody, not {controller!r}")
            tap = running.enter_context(record(robot, law)) if record is not None else None
        if progress is not None:
            progress.reset()  # its rate counts ticks from the first one, not the set-up
        result = run_loop(robot, law, options.duration, progress,
                          hooks=(tap,) if tap is not None else ())
    out = {"backend": backend, "controller": controller,
           "model_error": options.model_error,
           "plant_error": backend_options.get("plant_error", "nominal"), **asdict(result),
           "real_time_factor": result.real_time_factor, **backend_counts(robot)}
    if isinstance(law, WholeBodyRun):
        out.update(law.summary())
        if log:
            law.save(log)
    return out
