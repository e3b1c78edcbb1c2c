"""``hoapstack log info|recover|export|plot``: the tools for MCAP recordings.

Example::

    hoapstack log info run.mcap --json
    hoapstack log recover killed.mcap -o saved.mcap
    hoapstack log export run.mcap --npz -o run.npz
    hoapstack log plot run.mcap -o run.png

A bad file (missing, not MCAP, truncated, corrupt, an unknown schema version, another
robot model) ends in one line naming the file and the problem (exit code 1).
"""

from __future__ import annotations

from pathlib import Path

from hoapstack.commands.common import UsageError, print_json


def register(sub) -> None:
    p = sub.add_parser("log", help="inspect, recover, export and plot MCAP recordings",
                       description="Tools for the MCAP recordings of hoapstack runs.")
    logs = p.add_subparsers(dest="log_command", metavar="ACTION", parser_class=type(p))
    info = logs.add_parser("info", help="channels, counts, rates, gaps, metadata")
    info.add_argument("file")
    info.add_argument("--json", action="store_true", help="print one JSON object")
    info.set_defaults(func=run_info)
    rec = logs.add_parser("recover", help="save the intact part of a killed recording")
    rec.add_argument("file")
    rec.add_argument("-o", "--output", required=True, help="the new, indexed MCAP file")
    rec.add_argument("--json", action="store_true", help="print one JSON object")
    rec.set_defaults(func=run_recover)
    exp = logs.add_parser("export", help="the recording as arrays")
    exp.add_argument("file")
    exp.add_argument("--npz", action="store_true", help="write a numpy .npz (the format)")
    exp.add_argument("-o", "--output", help="output file (default: FILE with .npz)")
    exp.add_argument("--any-model", action="store_true",
                     help="export a recording made with another URDF too")
    exp.set_defaults(func=run_export)
    plot = logs.add_parser("plot", help="CoM, ZMP in the support polygon, joint tracking")
    plot.add_argument("file")
    plot.add_argument("-o", "--output", help="PNG file (default: FILE with .png)")
    plot.set_defaults(func=run_plot)
    p.set_defaults(func=_no_action)


def _no_action(args) -> int:
    raise UsageError("hoapstack log: give an action: info, recover, export or plot")


def run_info(args) -> int:
    from hoapstack.deploy.record.logs.info import format_info, info

    out = info(args.file)
    if args.json:
        print_json(out)
    else:
        print(format_info(out))
    return 0


def run_recover(args) -> int:
    from hoapstack.deploy.record.logs.recover import recover

    out = recover(args.file, args.output)
    if args.json:
        print_json(out)
    else:
        state = "complete" if out["was_complete"] else "truncated"
        print(f"{out['output']}: {out['messages']} messages from {out['chunks']} intact "
              f"chunks of {out['input']} ({state}, {out['input_bytes']} bytes)")
    return 0


def run_export(args) -> int:
    from hoapstack.deploy.record.logs.export import export_npz

    if not args.npz:
        raise UsageError("hoapstack log export: choose a format: --npz")
    output = args.output or str(Path(args.file).with_suffix(".npz"))
    shapes = export_npz(args.file, output, check_urdf=not args.any_model)
    print(f"{output}: {len(shapes)} arrays")
    return 0


def run_plot(args) -> int:
    from hoapstack.deploy.record.logs.plot import plot

    output = args.output or str(Path(args.file).with_suffix(".png"))
    out = plot(args.file, output)
    margin = out["zmp_min_margin_m"]
    print(f"{out['output']}: {out['ticks']} ticks, {out['duration_s']:.2f} s, "
          + ("no controller ran" if margin is None else f"ZMP margin >= {margin * 1000:.1f} mm"))
    return 0
