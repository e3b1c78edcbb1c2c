"""``hoapstack replay``: run a recording's inputs again and compare.

Example::

    hoapstack replay runs/20261215T072400Z-hoap2.mcap --mode controller --json

``--mode controller``: a fresh whole-body controller on the recorded sensor frames and CoM
references (:func:`hoapstack.deploy.record.replay.controller.replay_controller`);
``max_divergence`` is 0 for a recording made by this version. A bad file or one without
the controller's inputs is one line naming the problem (exit 1, as is a divergence).

``--mode sim``: the recorded targets played into DART open loop from the run's start
posture (:func:`hoapstack.deploy.record.replay.sim.replay_sim`): RMS and max joint
difference per joint and overall, a PNG (``--png``, default ``FILE.sim.png``).

``--mode republish [--speed K|max]``: every recorded message on Zenoh under
``hoapstack/<robot id>/replay/<topic>`` at the recorded timing
(:mod:`hoapstack.deploy.record.replay.republish`; ``--listen/--connect`` as for deploy).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from hoapstack.commands.common import print_json
from hoapstack.deploy import bus as busmod

MODES = ("controller", "sim", "republish")


def register(sub) -> None:
    p = sub.add_parser("replay", help="replay a recording (controller regression check)",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("file", type=Path, help="the MCAP recording")
    p.add_argument("--mode", choices=MODES, default="controller",
                   help="controller: rerun the whole-body controller on the recorded inputs; "
                        "sim: play the recorded targets into DART")
    p.add_argument("--png", type=Path, help="--mode sim: the plot (default FILE.sim.png)")
    p.add_argument("--speed", type=_speed, default=1.0, metavar="K|max",
                   help="--mode republish: playback speed (default 1) or max")
    p.add_argument("--robot-id", help="--mode republish: under this robot id (default the "
                                      "recording's)")
    busmod.add_arguments(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def _speed(text: str) -> float | None:
    if text == "max":
        return None
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not value > 0:
        raise argparse.ArgumentTypeError(f"speed must be > 0 or max, got {text!r}")
    return value


def run(args: argparse.Namespace) -> int:
    if args.mode == "sim":
        return _sim(args)
    if args.mode == "republish":
        return _republish(args)
    from hoapstack.deploy.record.replay.controller import replay_controller

    out = replay_controller(args.file)
    if args.json:
        print_json(out)
    else:
        print(f"{args.file}: {out['ticks']} controller ticks replayed ({out['start']} start), "
              f"max divergence {out['max_divergence']:.3g} (targets "
              f"{out['max_target_divergence']:.3g} rad, velocities "
              f"{out['max_velocity_divergence']:.3g} rad/s)")
    return 0 if out["max_divergence"] == 0 else 1


def _sim(args: argparse.Namespace) -> int:
    from hoapstack.deploy.record.replay.sim import replay_sim

    png = args.png or args.file.with_suffix(".sim.png")
    out = replay_sim(args.file, png)
    if args.json:
        print_json(out)
    else:
        print(f"{args.file}: {out['ticks']} ticks into DART: joint RMS {out['rms_rad']:.3g} rad, "
              f"max {out['max_rad']:.3g} rad ({out['worst_joint']}); plot {png}")
        if out["error"]:
            print(f"simulation error: {out['error']}")
    return 1 if out["error"] else 0


def _republish(args: argparse.Namespace) -> int:
    from hoapstack.deploy.bus import Bus
    from hoapstack.deploy.record.logs.reader import scan
    from hoapstack.deploy.record.replay.republish import republish

    robot_id = args.robot_id or scan(args.file).metadata.get("recording", {}).get(
        "robot_id", "hoap2")
    with Bus(busmod.config_from_args(args), robot_id) as bus:
        out = republish(args.file, bus, args.speed)
    if args.json:
        print_json(out)
    else:
        print(f"{args.file}: {out['published']} messages republished in "
              f"{out['wall_seconds']:.2f} s ({out['recorded_seconds']:.2f} s recorded)")
    return 0
