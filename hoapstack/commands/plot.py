"""``hoapstack plot``: a PNG of CoM, ZMP and the support polygon over time from a run log.

Example::

    hoapstack sim --controller wholebody --duration 3 --punch --log run.npz
    hoapstack plot run.npz -o run.png

The log is the ``.npz`` that ``hoapstack sim --log`` writes (format in
:mod:`hoapstack.runtime.scenario`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hoapstack.commands.common import print_json


def register(sub) -> None:
    p = sub.add_parser("plot", help="plot CoM, ZMP and the support polygon of a run log",
                       description="Write a PNG of the CoM (true and estimated), its reference, "
                                   "the measured and objective ZMP and the support polygon over "
                                   "time, from a run log written by `hoapstack sim --log`.")
    p.add_argument("log", help="run log (.npz) from `hoapstack sim --log`")
    p.add_argument("-o", "--output", help="PNG to write (default: the log's name with .png)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def plot_run(log: dict, path: Path, title: str = "") -> None:
    """Three panels: x(t) and y(t) with the polygon's extent shaded, and the top view."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, poly = log["t"], log["polygon"]
    fig = plt.figure(figsize=(11, 7.5))
    grid = fig.add_gridspec(2, 2, width_ratios=(2.2, 1))
    for row, (axis, name) in enumerate(((0, "x"), (1, "y"))):
        ax = fig.add_subplot(grid[row, 0])
        lo, hi = poly[:, axis].min(), poly[:, axis].max()
        ax.axhspan(lo, hi, color="0.92", label="support polygon")
        ax.plot(t, log["zmp"][:, axis], color="tab:orange", lw=0.7, label="ZMP (measured)")
        ax.plot(t, log["zmp_objective"][:, axis], color="tab:red", lw=1.0, ls="--",
                label="objective ZMP")
        ax.plot(t, log["com_ref"][:, axis], color="k", lw=1.0, ls=":", label="CoM reference")
        if np.isfinite(log["com_true"]).all():
            ax.plot(t, log["com_true"][:, axis], color="tab:blue", lw=1.4, label="CoM (true)")
        ax.plot(t, log["com"][:, axis], color="tab:cyan", lw=0.8, ls="-.", label="CoM (estimate)")
        ax.set_ylabel(f"{name} [m]")
        ax.set_ylim(lo - 0.01, hi + 0.01)
        ax.grid(alpha=0.3)
        if row == 0:
            ax.legend(loc="upper left", fontsize=7, ncol=3)
        else:
            ax.set_xlabel("t [s]")
    top = fig.add_subplot(grid[:, 1])
    closed = np.vstack([poly, poly[:1]])
    top.fill(closed[:, 0], closed[:, 1], color="0.92", label="support polygon")
    top.plot(closed[:, 0], closed[:, 1], color="0.5", lw=0.8)
    top.plot(log["zmp"][:, 0], log["zmp"][:, 1], color="tab:orange", lw=0.5, label="ZMP")
    com = log["com_true"] if np.isfinite(log["com_true"]).all() else log["com"]
    top.plot(com[:, 0], com[:, 1], color="tab:blue", lw=1.4, label="CoM")
    top.set_aspect("equal")
    top.set_xlabel("x [m]")
    top.set_ylabel("y [m]")
    top.grid(alpha=0.3)
    top.legend(fontsize=7, loc="lower right")
    fig.suptitle(title or "whole-body run: CoM, ZMP and support polygon")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(args) -> int:
    from hoapstack.runtime.scenario import load_log  # the controller (numba): only to run

    log = load_log(args.log)
    out = Path(args.output) if args.output else Path(args.log).with_suffix(".png")
    summary = log["meta"].get("summary", {})
    title = (f"{Path(args.log).name}: CoM RMS error "
             f"{summary.get('com_rms_error_m', float('nan')) * 1000:.2f} mm, min ZMP margin "
             f"{summary.get('zmp_min_margin_m', float('nan')) * 1000:.1f} mm")
    plot_run(log, out, title)
    if args.json:
        print_json({"png": str(out), "ticks": int(len(log["t"])), "summary": summary})
    else:
        print(f"wrote {out}")
    return 0
