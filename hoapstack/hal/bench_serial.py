"""``hoapstack bench serial``: the round trip of one tick over the pseudo-terminal.

Example::

    hoapstack bench serial --ticks 5000 --json

Starts ``hoapstack emulate`` in a child process (kinematic plant by default,
so the figure is the link's cost rather than the physics'), drives the
Hoap2Backend through ``ticks`` active ticks of a slow joint motion, and
reports the send -> answer time of each tick (TARGET out, STATE in: encode,
pty write, the emulator's decode + plant tick + encode, pty read, decode) as
p50 / p99 / max in microseconds and as a share of the 1 ms budget, with the
backend's loop statistics and link counters.
"""

from __future__ import annotations

import sys
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from hoapstack.commands.common import positive_int
from hoapstack.hal.backend import DT
from hoapstack.hal.emulator_process import EmulatorProcess
from hoapstack.hal.hoap2 import Hoap2Backend
from hoapstack.hal.types import JointCommand


@dataclass(frozen=True, slots=True)
class SerialBench:
    """Round-trip figures [us] and their share of the 1 ms tick."""

    plant: str
    ticks: int
    rtt_p50_us: float
    rtt_p99_us: float
    rtt_max_us: float
    budget_share_p50: float
    budget_share_p99: float
    loop: dict
    link: dict


def bench_serial(ticks: int = 5000, plant: str = "kinematic", progress=None) -> SerialBench:
    """Run the benchmark (see the module docstring)."""
    with tempfile.TemporaryDirectory(prefix="hoap2-bench-") as tmp:
        with EmulatorProcess(Path(tmp) / "hoap2", plant=plant) as emu:
            backend = Hoap2Backend(port=str(emu.link), deadline=0.5, device_deadline=5.0,
                                   timeout=0.01)
            with backend:
                backend.activate()
                q0 = np.array(backend.read().q)
                backend.n_round_trips = 0  # count the active ticks only
                for k in range(ticks):
                    backend.read()
                    backend.write(JointCommand(q0 + 0.05 * np.sin(k * 0.002)))
                    backend.step()
                    if progress is not None and (k + 1) % 100 == 0:
                        progress.update(100)
                rtt = backend.round_trip_samples() * 1e6
                loop = backend.loop.summary().as_dict()
                link = backend.counters.as_dict()
    p50, p99 = float(np.percentile(rtt, 50)), float(np.percentile(rtt, 99))
    budget = DT * 1e6
    return SerialBench(plant, ticks, p50, p99, float(rtt.max()), p50 / budget, p99 / budget,
                       loop, link)


def register(sub) -> None:
    """Add ``serial`` under ``hoapstack bench``."""
    p = sub.add_parser("serial", help="round trip per tick over the pty (p50/p99 us)",
                       description="Time the TARGET -> STATE round trip of the serial backend "
                                   "against the emulator on a pseudo-terminal.")
    add_arguments(p)
    p.set_defaults(func=run)


def add_arguments(p) -> None:
    p.add_argument("--ticks", type=positive_int, default=5000,
                   help="active ticks to time (default 5000)")
    p.add_argument("--plant", choices=("kinematic", "dart"), default="kinematic",
                   help="the emulator's plant (default kinematic: the link's own cost)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def run(args) -> int:
    from tqdm import tqdm

    from hoapstack.commands.common import print_json

    with tqdm(total=args.ticks, unit="tick", file=sys.stderr, leave=False) as bar:
        result = bench_serial(args.ticks, args.plant, bar)
    if args.json:
        print_json(asdict(result))
    else:
        print(f"serial round trip over a pty ({result.plant} plant, {result.ticks} ticks): "
              f"p50 {result.rtt_p50_us:.0f} us, p99 {result.rtt_p99_us:.0f} us, "
              f"max {result.rtt_max_us:.0f} us; {result.budget_share_p50:.0%} (p50) / "
              f"{result.budget_share_p99:.0%} (p99) of the 1 ms budget; "
              f"{result.link['timeouts']} timeouts, {result.link['crc_errors']} CRC errors")
    return 0
