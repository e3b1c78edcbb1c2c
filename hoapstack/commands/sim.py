"""``hoapstack sim``: run a backend in the crouched stance under a controller.

Example::

    hoapstack sim --duration 10 --json
    hoapstack sim --duration 5 --backend mock --model-error body_com_x_plus_1cm

The library part is :func:`run_loop` (a configured backend, a controller
callable ``frame -> JointCommand``, a duration) returning a :class:`RunResult`;
the command only parses, builds and prints. Controllers are looked up in
:data:`CONTROLLERS` (name -> ``"module:factory"``, the factory called as
``factory(backend, args)``), backends in :mod:`hoapstack.hal.registry`, and
backend-specific options come from :data:`BACKEND_OPTIONS` (name -> function
``args -> dict``), so a new controller or backend is a one-line addition.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable
from dataclasses import asdict

from hoapstack.commands import serial_options
from hoapstack.commands.common import positive_float, print_json
from hoapstack.constants import TICK
from hoapstack.hal.exceptions import HalError
from hoapstack.hal.registry import make_backend, names
from hoapstack.runtime.loop import run_loop

CONTROLLERS: dict[str, str] = {
    "hold": "hoapstack.runtime.loop:joint_hold",
    "wholebody": "hoapstack.runtime.scenario:make_sim_controller",
}

def _dart_options(args) -> dict:
    options = {"realtime": args.realtime}
    if args.model_error:
        options["model_error"] = args.model_error
    return options


def _mock_options(args) -> dict:
    if args.model_error:
        raise HalError("--model-error needs a simulated robot with dynamics (--backend dart)")
    return {}


BACKEND_OPTIONS: dict[str, Callable] = {"dart": _dart_options, "mock": _mock_options,
                                        "hoap2": serial_options.backend_options}


def _sim_extras(backend) -> dict:
    """Servo torque saturations and late real-time ticks; None where a backend cannot know
    (the serial robot does not report torques), so every backend prints the same keys."""
    servo = getattr(backend, "servo", None)
    saturated = getattr(servo, "saturated", None)
    late = getattr(backend, "late_ticks", None)
    return {"torque_saturations": int(saturated.sum()) if saturated is not None else None,
            "late_ticks": int(late) if late is not None else None}


def _load(target: str):
    module, _, name = target.partition(":")
    return getattr(importlib.import_module(module), name)


def add_arguments(p) -> None:
    """The sim options (shared with commands that run a stance)."""
    p.add_argument("--duration", type=positive_float, default=10.0, metavar="S",
                   help="seconds to run (> 0, default 10)")
    p.add_argument("--backend", choices=names(), default="dart", help="robot backend")
    p.add_argument("--controller", choices=tuple(CONTROLLERS), default="hold",
                   help="controller (hold: joint hold of the start posture; wholebody: "
                        "the CoM/ZMP controller)")
    _wholebody_arguments(p)
    p.add_argument("--model-error", metavar="PRESET",
                   help="perturb the simulated robot: right_hand_mass_x2, body_com_x_plus_1cm")
    p.add_argument("--realtime", action="store_true", help="pace to the wall clock")
    serial_options.add_arguments(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")


def _wholebody_arguments(p) -> None:
    """Options of ``--controller wholebody`` (see hoapstack.runtime.scenario)."""
    g = p.add_argument_group("wholebody controller")
    g.add_argument("--com-ref", metavar="REF", default="hold",
                   help="CoM reference along the psi line: hold | step:SIZE_M[:T0_S] | "
                        "sine:AMP_M:FREQ_HZ[:T0_S] (default hold)")
    g.add_argument("--push", type=positive_float, metavar="IMPULSE_NS",
                   help="push the torso with this impulse [N s] over 0.1 s")
    g.add_argument("--push-dir", choices=("x", "y"), default="x", help="push direction")
    g.add_argument("--push-at", type=positive_float, default=1.0, metavar="S",
                   help="push time [s] (default 1)")
    g.add_argument("--punch", action="store_true", help="run the right-arm punch at the ball")
    g.add_argument("--log", metavar="PATH", help="write the run log (.npz) for hoapstack plot")


def register(sub) -> None:
    p = sub.add_parser("sim", help="run the simulated robot holding the crouched stance",
                       description="Run a backend (DART by default) in the crouched stance "
                                   "under a controller and report whether it fell, the CoM "
                                   "drift and the HAL clamp counts.")
    add_arguments(p)
    p.set_defaults(func=run)


def run(args) -> int:
    options = BACKEND_OPTIONS.get(args.backend, lambda a: {})(args)
    backend = make_backend(args.backend, **options)
    from tqdm import tqdm

    with backend:
        backend.activate()
        controller = _load(CONTROLLERS[args.controller])(backend, args)
        if getattr(args, "log", None) and not hasattr(controller, "save"):
            raise HalError(f"--log needs --controller wholebody, not {args.controller!r}")
        with tqdm(total=round(args.duration / TICK), unit="tick", file=sys.stderr,
                  leave=False, mininterval=0.5) as bar:
            result = run_loop(backend, controller, args.duration, bar)
    out = {"backend": args.backend, "controller": args.controller,
           "model_error": args.model_error, **asdict(result),
           "real_time_factor": result.real_time_factor, **_sim_extras(backend)}
    if hasattr(controller, "summary"):  # the wholebody run's metrics
        out.update(controller.summary())
    if getattr(args, "log", None):
        controller.save(args.log)
    if args.json:
        print_json(out)
    else:
        verdict = "FELL" if result.fell else "stood"
        print(f"{verdict} for {result.sim_seconds:.3f} s ({args.backend}, {args.controller}): "
              f"CoM drift {result.com_drift_m * 1000:.2f} mm, {result.clamp_count} clamps, "
              f"real-time factor {result.real_time_factor:.2f}")
        if result.error:
            print(f"backend error: {result.error}")
    return 1 if result.error else 0
