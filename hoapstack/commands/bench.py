"""``hoapstack bench``: speed measurements, one sub-benchmark per library module.

Example::

    hoapstack bench sim --json
    hoapstack bench serial --ticks 5000 --plot rtt.png
    hoapstack bench controller --no-punch
    hoapstack bench zenoh --json
    hoapstack bench train --baseline 2b8d986
    hoapstack bench train --baseline none --executor local,ray --json
    hoapstack bench fidelity --physics-dt 0.0005
    hoapstack bench estop --stops 20 --json

The measuring lives in :mod:`hoapstack.bench` (``measure`` / ``bench_serial``
and ``format_report``); this module only parses the options, shows progress on
stderr and prints the figures (``--json``: one JSON object). Benchmarks print
figures; tests never assert them.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hoapstack.argtypes import int_in_range
from hoapstack.commands.common import positive_float, positive_int, print_json


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``bench`` and its ``sim``, ``serial`` and ``controller`` benchmarks."""
    p = sub.add_parser("bench", help="speed benchmarks (bench sim, ...)",
                       description="Speed benchmarks; each prints its figures (--json: one "
                                   "JSON object).")
    inner = p.add_subparsers(dest="bench", metavar="BENCH", parser_class=type(p))
    _register_sim(inner)
    _register_serial(inner)
    _register_controller(inner)
    _register_mcap(inner)
    _register_zenoh(inner)
    _register_train(inner)
    _register_fidelity(inner)
    _register_estop(inner)
    p.set_defaults(func=lambda args: _missing(p))


def _missing(parser: argparse.ArgumentParser) -> int:
    parser.print_help()
    return 2


def _add_sim_setting(p: argparse.ArgumentParser) -> None:
    """--servo-model and --physics-dt: the DART setting a benchmark runs."""
    from hoapstack.hal.dart.world import SERVO_MODELS

    p.add_argument("--servo-model", choices=tuple(SERVO_MODELS), default="explicit",
                   help="the simulated servos (default explicit: PD on each step)")
    p.add_argument("--physics-dt", type=positive_float, default=None, metavar="S",
                   help="the physics step [s] (default: the servo model's)")


def _sim_fields(args: argparse.Namespace) -> dict:
    """The DartConfig fields of --servo-model and --physics-dt (refused early when bad)."""
    from hoapstack.hal.registry import make_config

    fields: dict = {}
    if args.servo_model != "explicit":
        fields["servo_model"] = args.servo_model
    if args.physics_dt is not None:
        fields["physics_dt"] = args.physics_dt
    make_config("dart", **fields)
    return fields


# -- bench fidelity ------------------------------------------------------------------------
def _register_fidelity(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("fidelity", help="a faster DART setting against the reference servo",
                       description="Punch, push and eval of examples/learned.npz with a DART "
                                   "setting and with the 0.2 ms explicit servo: survival, ball "
                                   "momentum (2 %%), eval (3 %%), chatter, saturations.")
    _add_sim_setting(p)
    p.add_argument("--runs", type=positive_int, default=2, help="eval runs (default 2)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_fidelity)


def run_fidelity(args: argparse.Namespace) -> int:
    """``hoapstack bench fidelity``: :func:`hoapstack.bench.fidelity.compare`; exit 1 on a
    failed criterion."""
    from tqdm import tqdm

    from hoapstack.bench import fidelity

    fields = _sim_fields(args)
    with tqdm(total=6, desc="bench fidelity", file=sys.stderr, leave=False) as bar:
        out = fidelity.compare(fields, args.runs, progress=bar)
    if args.json:
        print_json(out)
    else:
        print(fidelity.format_report(out))
    return 0 if out["passed"] else 1


# -- bench sim --------------------------------------------------------------------------
def _register_sim(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sim", help="real-time factor of the DART HOAP-2, physics and HAL",
                       description="how fast the DART HOAP-2 runs, and where the time goes.")
    p.add_argument("--seconds", type=positive_float, default=2.0, metavar="S",
                   help="simulated seconds per timing (default 2)")
    _add_sim_setting(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_sim)


def run_sim(args: argparse.Namespace) -> int:
    """``hoapstack bench sim``: :func:`hoapstack.bench.sim.measure`, printed."""
    from tqdm import tqdm

    from hoapstack.bench import sim

    fields = _sim_fields(args)
    with tqdm(total=4, desc="bench sim", file=sys.stderr, leave=False) as bar:
        out = sim.measure(args.seconds, bar, fields=fields)
    if args.json:
        print_json(out)
    else:
        print(sim.format_report(out))
    return 0


# -- bench serial -----------------------------------------------------------------------
def _register_serial(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("serial", help="round trip per tick over the pty (p50/p99 us)",
                       description="Time the TARGET -> STATE round trip of the serial backend "
                                   "against the emulator on a pseudo-terminal.")
    p.add_argument("--ticks", type=positive_int, default=5000,
                   help="active ticks to time (default 5000)")
    p.add_argument("--plant", choices=("kinematic", "dart"), default="kinematic",
                   help="the emulator's plant (default kinematic: the link's own cost)")
    p.add_argument("--plot", metavar="PNG", help="write a histogram of the round trips")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_serial)


def run_serial(args: argparse.Namespace) -> int:
    """``hoapstack bench serial``: :func:`hoapstack.bench.serial.bench_serial`, printed."""
    from tqdm import tqdm

    from hoapstack.bench import serial

    with tqdm(total=args.ticks, unit="tick", file=sys.stderr, leave=False) as bar:
        result = serial.bench_serial(args.ticks, args.plant, bar)
    if args.plot:
        serial.plot_round_trips(result, args.plot)
    if args.json:
        print_json(result.as_dict())
    else:
        print(serial.format_report(result))
    return 0


# -- bench controller -------------------------------------------------------------------
def _register_controller(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("controller", help="whole-body controller tick time (p50/p99 us)",
                       description="Time Controller.tick on the DART robot (lock-stepped), "
                                   "tick only, in microseconds.")
    p.add_argument("--ticks", type=positive_int, default=3000,
                   help="ticks to time (default 3000 = the 3 s punch)")
    p.add_argument("--no-punch", action="store_true", help="quiet stance instead of the punch")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_controller)


def run_controller(args: argparse.Namespace) -> int:
    """``hoapstack bench controller``: :func:`hoapstack.bench.controller.measure`, printed."""
    from tqdm import tqdm

    from hoapstack.bench import controller

    with tqdm(total=args.ticks, unit="tick", file=sys.stderr, leave=False,
              mininterval=0.5) as bar:
        out = controller.measure(args.ticks, not args.no_punch, bar)
    if args.json:
        print_json(out)
    else:
        print(controller.format_report(out))
    return 0


# -- bench mcap -------------------------------------------------------------------------
def _register_mcap(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("mcap", help="what recording costs the control thread (p50/p99 us)",
                       description="Run the whole-body controller on DART without and with the "
                                   "MCAP recorder (each mode) and time the control thread's "
                                   "cost per tick, the writer's throughput and the file size.")
    p.add_argument("--ticks", type=positive_int, default=3000,
                   help="ticks per run (default 3000)")
    p.add_argument("--mode", choices=("process", "feeder", "thread", "all"), default="all",
                   help="recorder mode(s) to time (default all)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_mcap)


def run_mcap(args: argparse.Namespace) -> int:
    """``hoapstack bench mcap``: :func:`hoapstack.bench.mcap.measure`, printed."""
    from hoapstack.bench import mcap

    modes = mcap.MODES if args.mode == "all" else (args.mode,)
    out = mcap.measure(args.ticks, modes)
    if args.json:
        print_json(out)
    else:
        print(mcap.format_report(out))
    return 0


# -- bench zenoh ------------------------------------------------------------------------
def _register_zenoh(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("zenoh", help="command latency, 1 kHz state loss, node overruns",
                       description="Time the Zenoh bus between two processes on this host: "
                                   "command latency policy -> robot (p50/p99/max), states "
                                   "published at 1 kHz and lost, loop overruns; then the robot "
                                   "node's overruns with both deploy nodes running on DART.")
    p.add_argument("--states", type=positive_int, default=5000,
                   help="states published at 1 kHz (default 5000)")
    p.add_argument("--deploy-seconds", type=float, default=3.0, metavar="S",
                   help="robot-clock seconds of the deploy part (default 3; 0 skips it)")
    p.add_argument("--policy", type=Path, default=Path("examples/learned.npz"),
                   help="learned.npz of the deploy part (default examples/learned.npz)")
    p.add_argument("--rt-priority", type=int_in_range(1, 99), metavar="N",
                   help="run the wire part's 1 kHz robot loop under SCHED_FIFO at N, as a "
                        "robot host would (reported as refused where not permitted)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_zenoh)


def run_zenoh(args: argparse.Namespace) -> int:
    """``hoapstack bench zenoh``: :func:`hoapstack.bench.zenoh.measure`, printed."""
    from hoapstack.bench import zenoh

    out = zenoh.measure(args.states, args.deploy_seconds, args.policy, args.rt_priority)
    if args.json:
        print_json(out)
    else:
        print(zenoh.format_report(out))
    return 0


# -- bench estop ------------------------------------------------------------------------
def _register_estop(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("estop", help="e-stop receipt -> hold (ticks), -> device ESTOP, ack",
                       description="E-stops over Zenoh on loopback to a 1 kHz loop with the "
                                   "robot node's e-stop guard: receipt -> first held target "
                                   "(robot ticks), the acknowledgement's round trip, the same "
                                   "with the loop stalled, and receipt -> the device's ESTOP "
                                   "frame through hoapstack emulate (kinematic plant).")
    p.add_argument("--stops", type=positive_int, default=20,
                   help="stops per part (default 20)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_estop)


def run_estop(args: argparse.Namespace) -> int:
    """``hoapstack bench estop``: :func:`hoapstack.bench.estop.measure`, printed."""
    from hoapstack.bench import estop

    out = estop.measure(args.stops)
    if args.json:
        print_json(out)
    else:
        print(estop.format_report(out))
    return 0


# -- bench train ------------------------------------------------------------------------
def _register_train(sub: argparse._SubParsersAction) -> None:
    from hoapstack.bench.baseline import BASELINE
    from hoapstack.constants import TRAINING_PHYSICS_DT

    p = sub.add_parser("train", help="training episodes per core-second against a baseline "
                                     "revision; rollout episodes/s per executor",
                       description="Episodes per core-second of the default task, this tree "
                                   "beside a baseline revision, alternating (--baseline; the "
                                   "issue-12 goal is 2x against " + BASELINE + "), and with "
                                   "--executor the same exploring episodes of the short task "
                                   "on each executor with 1 and 2 workers: episodes/s, the "
                                   "scaling, and Ray's overhead over the local pool.")
    p.add_argument("--baseline", default=BASELINE, metavar="REV|DIR",
                   help=f"git revision or source folder to compare with (default {BASELINE}; "
                        "none: skip)")
    p.add_argument("--rounds", type=positive_int, default=2,
                   help="alternating rounds of this tree and the baseline (default 2)")
    p.add_argument("--probe-episodes", type=positive_int, default=3, metavar="N",
                   help="timed episodes per side and round (default 3)")
    p.add_argument("--physics-dt", type=positive_float, default=None, metavar="S",
                   help="this tree's physics step [s] (default: each tree trains on its own "
                        f"training step, here {TRAINING_PHYSICS_DT})")
    p.add_argument("--executor", default="", metavar="LIST",
                   help="executors to time too, comma-separated: local, ray (default none)")
    p.add_argument("--episodes", type=positive_int, default=8,
                   help="episodes per executor timing (default 8)")
    p.add_argument("--ray-address", metavar="ADDR",
                   help="a running Ray cluster (default: a local Ray instance)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_train)


def run_train(args: argparse.Namespace) -> int:
    """``hoapstack bench train``: :func:`hoapstack.bench.baseline.compare` and
    :func:`hoapstack.bench.train.measure`, printed."""
    from tqdm import tqdm

    from hoapstack.bench import baseline
    from hoapstack.commands.common import UsageError

    names = _executors(args)
    tree = None
    if args.baseline != "none":
        if args.physics_dt is not None:  # a bad step is refused before anything runs
            from hoapstack.hal.registry import make_config

            make_config("dart", physics_dt=args.physics_dt)
        try:
            tree = baseline.source_tree(args.baseline)
        except baseline.BaselineError as err:
            raise UsageError(f"--baseline: {err}") from None
    if tree is None and not names:
        raise UsageError("nothing to time: --baseline none and no --executor")
    from hoapstack.bench import train

    out: dict = {}
    timings = (2 * args.rounds if tree is not None else 0) + 2 * len(names)
    with tqdm(total=timings, desc="bench train", unit="timing", file=sys.stderr,
              leave=False) as bar:
        if tree is not None:
            out["per_core"] = baseline.compare(tree, args.probe_episodes, args.rounds,
                                               args.physics_dt or 0.0, progress=bar)
        if names:
            out |= train.measure(names, args.episodes, address=args.ray_address, progress=bar)
    if args.json:
        print_json(out)
        return 0
    if "per_core" in out:
        print(baseline.format_report(out["per_core"]))
    if names:
        print(train.format_report(out))
    return 0


def _executors(args: argparse.Namespace) -> tuple[str, ...]:
    """--executor's names, each checked (missing Ray is a usage error naming the extra)."""
    from hoapstack.cluster.executors import EXECUTORS, ExecutorChoice, MissingExtra
    from hoapstack.commands.common import UsageError

    names = tuple(n.strip() for n in args.executor.split(",") if n.strip())
    for name in names:
        if name not in EXECUTORS:
            raise UsageError(f"--executor: unknown executor {name!r}; valid: "
                             f"{', '.join(EXECUTORS)}")
        try:
            ExecutorChoice(name, args.ray_address).check()
        except MissingExtra as err:
            raise UsageError(str(err)) from None
    return names
