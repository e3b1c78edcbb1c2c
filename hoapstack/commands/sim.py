"""``hoapstack sim``: run a backend in the crouched stance under a controller.

Example::

    hoapstack sim --duration 10 --json
    hoapstack sim --duration 5 --controller wholebody --model-error body_com_x_plus_1cm
    hoapstack sim --duration 5 --plant-error tip_mass_x2

The library part is :func:`hoapstack.runtime.stance.run_stance`; the command only
parses, calls it and prints. Controllers come from
:data:`hoapstack.runtime.controllers.CONTROLLERS`, backends and their options from
:mod:`hoapstack.hal.registry` and their config dataclasses
(:func:`~hoapstack.commands.common.add_backend_arguments`).
"""

from __future__ import annotations

import argparse
import sys

from hoapstack.commands.common import (
    UsageError,
    add_backend_arguments,
    add_model_error_argument,
    backend_options,
    positive_float,
    print_json,
)
from hoapstack.constants import TICK
from hoapstack.runtime.controllers import CONTROLLERS, ControllerOptions


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The sim options (shared with commands that run a stance)."""
    p.add_argument("--duration", type=positive_float, default=10.0, metavar="S",
                   help="seconds to run (> 0, default 10)")
    p.add_argument("--controller", choices=tuple(CONTROLLERS), default="hold",
                   help="controller (hold: joint hold of the start posture; wholebody: "
                        "the CoM/ZMP controller)")
    _wholebody_arguments(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--record", metavar="FILE", help="record the run to this MCAP file "
                   "(hoapstack log / hoapstack replay read it)")
    add_backend_arguments(p)


def _wholebody_arguments(p: argparse.ArgumentParser) -> None:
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
    add_model_error_argument(g)


def register(sub) -> None:
    p = sub.add_parser("sim", help="run the simulated robot holding the crouched stance",
                       description="Run a backend (DART by default) in the crouched stance "
                                   "under a controller and report whether it fell, the CoM "
                                   "drift and the HAL clamp counts.")
    add_arguments(p)
    p.set_defaults(func=run)


def _recorder(args: argparse.Namespace, fields: dict):
    """The run_stance hook recording to ``--record FILE`` (None without it)."""
    path = getattr(args, "record", None)
    if not path:
        return None

    def hook(robot, law):
        from hoapstack.deploy.record.tap import recording

        conf = {"command": "sim", "backend": args.backend, "backend_options": fields,
                "controller": args.controller, "duration": args.duration,
                "com_ref": args.com_ref}
        return recording(path, robot, getattr(law, "controller", None), configuration=conf)

    return hook


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from hoapstack.runtime.stance import run_stance

    fields = backend_options(args)
    if args.model_error != "nominal" and args.controller != "wholebody":
        raise UsageError(f"--model-error is the whole-body controller's model error; "
                         f"controller {args.controller!r} has no model")
    options = ControllerOptions(duration=args.duration, com_ref=args.com_ref, push=args.push,
                                push_dir=args.push_dir, push_at=args.push_at, punch=args.punch,
                                model_error=args.model_error)
    # delay: no bar during the set-up (which says itself when slow); run_stance resets it
    # at the first tick, so that the rate it shows is the loop's
    with tqdm(total=round(args.duration / TICK), unit="tick", file=sys.stderr,
              leave=False, mininterval=0.5, delay=0.5) as bar:
        out = run_stance(args.backend, fields, args.controller, options,
                         log=args.log, progress=bar, record=_recorder(args, fields))
    if getattr(args, "record", None):
        out["recording"] = str(args.record)
    if args.json:
        print_json(out)
    else:
        verdict = "FELL" if out["fell"] else "stood"
        print(f"{verdict} for {out['sim_seconds']:.3f} s ({args.backend}, {args.controller}): "
              f"CoM drift {out['com_drift_m'] * 1000:.2f} mm, {out['clamp_count']} clamps, "
              f"real-time factor {out['real_time_factor']:.2f}")
        if out.get("safety_trip"):
            print(f"controller safety trip: {out['safety_trip']}")
        if out["error"]:
            print(f"backend error: {out['error']}")
    return 1 if out["error"] else 0
