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
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from contextlib import AbstractContextManager
from dataclasses import asdict
from pathlib import Path
from typing import Any

from hoapstack.hal.exceptions import HalError
from hoapstack.hal.registry import make_backend
from hoapstack.runtime.controllers import ControllerOptions, make_controller
from hoapstack.runtime.loop import Hook, backend_counts, run_loop
from hoapstack.runtime.scenario import WholeBodyRun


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
        progress: optional tqdm-like object, updated in ticks.
        record: the recorder: called with the active backend and the control law before
            the first tick, its context held around the loop and the :class:`Hook` it
            gives passed to the loop (``hoapstack sim --record``; the runtime does not
            import the recorder, which is in deploy).

    Returns:
        The report (see the module docstring); ``error`` is the backend's error reason.
    """
    robot = make_backend(backend, **backend_options)
    with robot:
        robot.activate()
        law = make_controller(controller, robot, options)
        if log and not isinstance(law, WholeBodyRun):
            raise HalError(f"--log needs --controller wholebody, not {controller!r}")
        with record(robot, law) if record is not None else contextlib.nullcontext() as tap:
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
