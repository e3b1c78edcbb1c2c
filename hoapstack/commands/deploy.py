"""``hoapstack deploy``: run a learned CoM policy on a robot over Zenoh.

Example::

    hoapstack deploy --backend dart --policy examples/learned.npz --json
    hoapstack deploy --backend dart --policy learned.npz --clock lockstep
    hoapstack deploy --backend hoap2 --port /tmp/hoap2 --yes --json   # against the emulator
    hoapstack deploy --backend hoap2 --port /tmp/hoap2 --yes --task punch \
        --mode com-trajectory --policy learned.npz        # the paper's toy car (docs/toy_car.md)
    hoapstack deploy --role robot --backend hoap2 --port /dev/ttyUSB0 --policy learned.npz \
        --zenoh-config lab-certs/robot.hoap2/zenoh.json5        # certs: hoapstack certs
    hoapstack deploy --role policy --policy learned.npz \
        --zenoh-config lab-certs/policy.hoap2.policy/zenoh.json5

``--role both`` (default) starts the robot node and the policy node as two processes on
this host, connected over loopback. A bus beyond loopback without TLS and access control
is refused unless ``--insecure``. See docs/deploy.md.
"""

from __future__ import annotations

import datetime
import json
import os
import sys
import tomllib
from pathlib import Path

from hoapstack.argtypes import int_in_range
from hoapstack.commands.common import (
    UsageError,
    add_backend_arguments,
    backend_options,
    positive_float,
    print_json,
)
from hoapstack.deploy import bus as busmod
from hoapstack.deploy.nodes.launch import (
    DEFAULT_LEASE,
    BusOptions,
    DeployPlan,
    run_both,
    run_policy,
    run_robot,
)
from hoapstack.deploy.nodes.policy import POLICY_MODES
from hoapstack.deploy.nodes.robot import CLOCKS, TASKS, RobotNodeConfig
from hoapstack.paths import default_calibration

SUMMARY = ("fell", "ticks", "overruns", "tick_rate", "rate_fraction", "commands_received",
           "commands_rejected", "stale_events", "ball_momentum", "handover_max_force_step_n",
           "latency_us_p50", "latency_us_p99", "stopped_by", "end_reason")


def register(sub) -> None:
    p = sub.add_parser("deploy", help="run a learned policy on a robot over Zenoh",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("--policy", type=Path, required=True, help="learned.npz")
    p.add_argument("--role", choices=["robot", "policy", "both"], default="both",
                   help="which node(s) to run here (default both, as two processes)")
    p.add_argument("--mode", choices=POLICY_MODES, default="feedback",
                   help="policy node: feedback (default) or com-trajectory")
    p.add_argument("--robot-id", default="hoap2", help="robot id, scopes every key")
    p.add_argument("--duration", type=positive_float,
                   help="robot clock [s] to run (default: the task's end + 0.5 s hold)")
    p.add_argument("--clock", choices=CLOCKS, default="realtime",
                   help="realtime (the backend paces) or lockstep (simulation: wait for "
                        "each decision's command)")
    p.add_argument("--task", choices=TASKS, default="auto",
                   help="punch, no-ball, or auto (default: punch where the backend has a "
                        "ball, else no-ball); punch on hoap2 strikes with the fist, what it "
                        "hits measured outside (the emulator's --target car --report)")
    p.add_argument("--ramp", type=positive_float, default=3.0,
                   help="realtime: ramp from the measured posture to the stance [s] (default 3)")
    p.add_argument("--lease", type=positive_float, default=DEFAULT_LEASE,
                   help=f"Zenoh transport lease [s] (default {DEFAULT_LEASE})")
    p.add_argument("--no-listen", action="store_true", help="listen on no endpoint")
    p.add_argument("--nice", type=int_in_range(0, 19), default=0, metavar="N",
                   help="lower this node's CPU priority by N first (os.nice; --role both "
                        "runs the policy node at 5)")
    p.add_argument("--backend-options-json", default="{}", help="(internal) backend options")
    p.add_argument("--yes", action="store_true", help="hoap2: no confirmation before servos on")
    p.add_argument("--record", metavar="FILE", help="robot node: record the run to this MCAP "
                   "file (default runs/<UTC time>-<robot id>.mcap)")
    p.add_argument("--no-record", action="store_true", help="robot node: do not record")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    busmod.add_arguments(p)
    add_backend_arguments(p)
    p.set_defaults(func=run)


def _confirm(args) -> None:
    """On the real robot, servos go on only after a yes (or --yes)."""
    if args.backend != "hoap2" or args.role == "policy" or args.yes:
        return
    if not sys.stdin.isatty():
        raise UsageError("--backend hoap2 switches the servos on: confirm on a terminal "
                         "or pass --yes (no terminal here)")
    answer = input(f"switch on the servos of robot {args.robot_id!r} and run "
                   f"{args.policy}? [y/N] ")
    if answer.strip().lower() not in ("y", "yes"):
        raise UsageError("not confirmed: servos stay off")


def _device(args, options: dict) -> dict:
    """hoap2: the port given, else the calibration file's ``device``; it must exist."""
    if args.backend != "hoap2" or args.role == "policy":
        return options
    port = options.get("port")
    if not port:
        path = default_calibration()
        with open(path, "rb") as fh:
            port = tomllib.load(fh).get("device")
        if not port:
            raise UsageError(f"--backend hoap2 needs --port PATH: no 'device' in {path}")
        options = options | {"port": str(port)}
    if "://" not in str(port) and not os.path.exists(str(port)):
        raise UsageError(f"serial device {port} does not exist (robot unplugged? wrong --port?)")
    return options


def _record_path(args) -> str | None:
    """Where the robot node records: ``--record``, else runs/<UTC time>-<robot id>.mcap."""
    if args.no_record or args.role == "policy":
        return None
    if args.record:
        return str(args.record)
    stamp = datetime.datetime.now(datetime.UTC).strftime("%Y%m%dT%H%M%SZ")
    return str(Path("runs") / f"{stamp}-{args.robot_id}.mcap")


def _plan(args) -> DeployPlan:
    if args.clock == "lockstep" and args.backend != "dart":
        raise UsageError("--clock lockstep needs a simulated robot (--backend dart)")
    options = json.loads(args.backend_options_json) | backend_options(args)
    options = {k: tuple(v) if isinstance(v, list) else v for k, v in options.items()}
    options = _device(args, options)
    listen = () if args.no_listen else (tuple(args.listen) if args.listen else None)
    bus = BusOptions(listen=listen, connect=tuple(args.connect), zenoh_config=args.zenoh_config,
                     lease=args.lease, insecure=args.insecure, scouting=args.scouting)
    bus.check()  # refuse an exposed bus before anything starts (exit 2, InsecureBus)
    robot = RobotNodeConfig(backend=args.backend, backend_options=options, clock=args.clock,
                            task=args.task, ramp=args.ramp, duration=args.duration,
                            record=_record_path(args))
    return DeployPlan(args.policy, args.robot_id, robot, args.mode, bus, nice=args.nice)


def run(args) -> int:
    plan = _plan(args)
    _confirm(args)
    if args.role == "robot":
        result = run_robot(plan)
    elif args.role == "policy":
        result = run_policy(plan)
    else:
        print(f"deploy: robot and policy node for {args.policy} on {args.backend} "
              f"(clock {args.clock}, mode {args.mode})", file=sys.stderr)
        result = run_both(plan)
    if args.json:
        print_json(result)
    else:
        for key in SUMMARY:
            if key in result:
                print(f"{key}: {result[key]}")
        if "policy" in result:
            print(f"policy: {result['policy']}")
    if result.get("fault"):  # the run ended on a fault of the robot: it failed, summary or not
        if args.role == "robot":  # launched by run_both, its stderr is the launcher's too
            print(f"error: the robot stopped on a fault: {result['fault']}", file=sys.stderr)
        return 1
    return 0
