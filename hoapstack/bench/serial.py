"""``hoapstack bench serial``: the round trip of one tick over the pseudo-terminal.

Example::

    hoapstack bench serial --ticks 5000 --json

Starts ``hoapstack emulate`` in a child process (kinematic plant by default,
so the figure is the link's cost rather than the physics'), drives the
SerialBackend through ``ticks`` active ticks of a slow joint motion, and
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
from hoapstack.constants import TICK
from hoapstack.hal.emulator.process import EmulatorProcess
from hoapstack.hal.serial.backend import SerialBackend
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
    samples_us: np.ndarray | None = None


def bench_serial(ticks: int = 5000, plant: str = "kinematic", progress=None) -> SerialBench:
    """Run the benchmark (see the module docstring)."""
    with tempfile.TemporaryDirectory(prefix="hoap2-bench-") as tmp:
        with EmulatorProcess(Path(tmp) / "hoap2", plant=plant) as emu:
            backend = SerialBackend(port=str(emu.link), deadline=0.5, device_deadline=5.0,
                                   timeout=0.01)
            with backend:
                backend.activate()
                q0 = np.array(backend.read().q)
                backend.timing.clear()  # time the active ticks only
                for k in range(ticks):
                    backend.read()
                    backend.write(JointCommand(q0 + 0.05 * np.sin(k * 0.002)))
                    backend.step()
                    if progress is not None and (k + 1) % 100 == 0:
                        progress.update(100)
                rtt = backend.timing.samples() * 1e6
                loop = backend.loop.summary().as_dict()
                link = backend.counters.as_dict()
    p50, p99 = float(np.percentile(rtt, 50)), float(np.percentile(rtt, 99))
    budget = TICK * 1e6
    return SerialBench(plant, ticks, p50, p99, float(rtt.max()), p50 / budget, p99 / budget,
                       loop, link, rtt)


def plot_round_trips(result: SerialBench, path: str | Path) -> None:
    """Histogram of the round trips [us] with p50, p99 and the 1 ms budget, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.5))
    rtt = result.samples_us
    ax.hist(rtt, bins=np.linspace(0, max(1200.0, float(np.percentile(rtt, 99.9))), 120),
            color="0.4")
    for x, label, style in ((result.rtt_p50_us, "p50", "-"), (result.rtt_p99_us, "p99", "--"),
                            (TICK * 1e6, "1 ms budget", ":")):
        ax.axvline(x, color="C3", linestyle=style, label=f"{label} {x:.0f} us")
    ax.set_xlabel("TARGET -> STATE round trip [us]")
    ax.set_ylabel("ticks")
    ax.set_yscale("log")
    ax.set_title(f"serial round trip over a pty, {result.plant} plant, {result.ticks} ticks")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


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
    p.add_argument("--plot", metavar="PNG", help="write a histogram of the round trips")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def run(args) -> int:
    from tqdm import tqdm

    from hoapstack.commands.common import print_json

    with tqdm(total=args.ticks, unit="tick", file=sys.stderr, leave=False) as bar:
        result = bench_serial(args.ticks, args.plant, bar)
    if args.plot:
        plot_round_trips(result, args.plot)
    if args.json:
        out = asdict(result)
        del out["samples_us"]
        print_json(out)
    else:
        print(f"serial round trip over a pty ({result.plant} plant, {result.ticks} ticks): "
              f"p50 {result.rtt_p50_us:.0f} us, p99 {result.rtt_p99_us:.0f} us, "
              f"max {result.rtt_max_us:.0f} us; {result.budget_share_p50:.0%} (p50) / "
              f"{result.budget_share_p99:.0%} (p99) of the 1 ms budget; "
              f"{result.link['timeouts']} timeouts, {result.link['crc_errors']} CRC errors")
    return 0
