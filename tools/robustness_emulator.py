"""The robustness table through the emulated hardware: ``deploy --backend hoap2`` against
``hoapstack emulate --plant dart --plant-error PRESET`` (issue 15), in each deploy mode.

Usage::

    python tools/robustness_emulator.py [--presets nominal,reality_gap] [--runs 3]
        [--modes feedback,com-trajectory] [--json]

Per preset and mode: falls, runs that ended held, the CoM model-error estimate the robot
node reported (mm), how far below the 1 kHz rate the serial loop ran. The serial robot has
no ball, so there is no momentum here (``hoapstack robustness`` measures it in simulation).
Loopback only; every emulator is stopped whatever happens.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from hoapstack.hal.emulator.process import EmulatorProcess

ROOT = Path(__file__).resolve().parents[1]
POLICY = ROOT / "examples" / "learned.npz"


def deploy(port: Path, mode: str, record: Path) -> dict:
    """One deploy run (both nodes) to its end: the robot node's JSON summary."""
    argv = [sys.executable, "-m", "hoapstack.cli", "deploy", "--backend", "hoap2",
            "--port", str(port), "--deadline", "0.2", "--yes", "--policy", str(POLICY),
            "--mode", mode, "--ramp", "1.0", "--record", str(record), "--json"]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=300, env=env)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f"deploy exited {proc.returncode}: {proc.stderr[-1500:]}")
    out = json.loads(lines[-1])
    return out.get("robot", out)


def one(preset: str, mode: str, folder: Path, k: int) -> dict:
    link = folder / f"hoap2-{preset}-{mode}-{k}"
    with EmulatorProcess(link, plant="dart", extra=["--plant-error", preset]) as emu:
        return deploy(emu.link, mode, folder / f"{preset}-{mode}-{k}.mcap")


def table(rows: dict) -> str:
    out = ["| plant error | mode | runs | falls | ended held | CoM bias estimate [mm] "
           "| rate fraction |", "|---|---|---|---|---|---|---|"]
    for (preset, mode), runs in rows.items():
        bias = np.array([r["com_bias_mm"] for r in runs if r.get("com_bias_mm")])
        b = (f"{bias[:, 0].mean():+.1f} +- {bias[:, 0].std():.1f}, "
             f"{bias[:, 1].mean():+.1f} +- {bias[:, 1].std():.1f}") if len(bias) else "-"
        rate = np.mean([r["rate_fraction"] for r in runs])
        out.append(f"| {preset} | {mode} | {len(runs)} | {sum(bool(r['fell']) for r in runs)} | "
                   f"{sum(bool(r['ended_held']) for r in runs)} | {b} | {rate:.2f} |")
    return "\n".join(out)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--presets", default="nominal,reality_gap")
    p.add_argument("--modes", default="feedback,com-trajectory")
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    rows: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        for preset in args.presets.split(","):
            for mode in args.modes.split(","):
                runs = []
                for k in range(args.runs):
                    print(f"{preset} {mode} run {k + 1}/{args.runs} ...", file=sys.stderr,
                          flush=True)
                    runs.append(one(preset, mode, Path(tmp), k))
                rows[(preset, mode)] = runs
    if args.json:
        print(json.dumps({f"{p}/{m}": r for (p, m), r in rows.items()}, default=str))
    else:
        print(table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
