"""The round trip of one tick over the pseudo-terminal (``hoapstack bench serial``).

Example::

    from hoapstack.bench.serial import bench_serial, format_report
    print(format_report(bench_serial(ticks=5000)))

Starts ``hoapstack emulate`` in a child process (kinematic plant by default,
so the figure is the link's cost rather than the physics'), drives the
SerialBackend through ``ticks`` active ticks of a slow joint motion, and
reports the send -> answer time of each tick (TARGET out, STATE in: encode,
pty write, the emulator's decode + plant tick + encode, pty read, decode) as
p50 / p99 / max in microseconds and as a share of the 1 ms budget, with the
backend's loop statistics and link counters.
"""

from __future__ import annotations

import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from hoapstack.bench import Progress
from hoapstack.constants import TICK
from hoapstack.exceptions import HoapError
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

    def as_dict(self) -> dict:
        """The figures without the samples (what ``--json`` prints)."""
        out = asdict(self)
        del out["samples_us"]
        return out


def bench_serial(ticks: int = 5000, plant: str = "kinematic",
                 progress: Progress | None = None) -> SerialBench:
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

    rtt = result.samples_us
    if rtt is None:
        raise HoapError("this serial benchmark result has no round-trip samples to plot")
    fig, ax = plt.subplots(figsize=(7, 3.5))
    bins = np.linspace(0, max(1200.0, float(np.percentile(rtt, 99.9))), 120)
    ax.hist(rtt, bins=bins.tolist(), color="0.4")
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


def format_report(result: SerialBench) -> str:
    """The figures of :func:`bench_serial` as one line of text."""
    return (f"serial round trip over a pty ({result.plant} plant, {result.ticks} ticks): "
            f"p50 {result.rtt_p50_us:.0f} us, p99 {result.rtt_p99_us:.0f} us, "
            f"max {result.rtt_max_us:.0f} us; {result.budget_share_p50:.0%} (p50) / "
            f"{result.budget_share_p99:.0%} (p99) of the 1 ms budget; "
            f"{result.link['timeouts']} timeouts, {result.link['crc_errors']} CRC errors")
