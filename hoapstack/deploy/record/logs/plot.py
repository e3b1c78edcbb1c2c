"""A recording at a glance (``hoapstack log plot FILE``): one PNG, matplotlib's Agg backend.

Three panels: the CoM (estimate, true CoM in simulation, desired) against time; the ZMP
(measured and desired) seen from above inside the support polygon; the joint tracking
(measured angle minus the target applied) of the leg joints. The support polygon is the
model's, at the first recorded posture with both feet flat, in the controller's frame
convention (x forward, origin between the soles). Ticks before the controller's first one
carry no estimate (the recorder writes zeros there): they are drawn as nothing, not as 0.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hoapstack.deploy.record.logs.export import load_arrays
from hoapstack.deploy.record.logs.reader import RecordingError


def support_polygon(q0: np.ndarray) -> np.ndarray:
    """The support polygon (k, 2) [m] of posture ``q0`` with both feet flat on z = 0."""
    from hoapstack.model import Hoap2Model

    model = Hoap2Model()
    return model.support_polygon(q0, model.standing_base(q0))


CONTROL_SERIES = ("control.com", "control.com_desired", "control.zmp", "control.zmp_desired",
                  "control.zmp_margin")
"""The controller's series: NaN on ticks without a controller (:func:`without_controller`)."""


def without_controller(a: dict[str, np.ndarray]) -> np.ndarray:
    """Per tick, whether no controller state exists yet: the recorder writes zeros for a tick
    without one, and a CoM estimate always has a height (about 0.26 m), never exactly 0."""
    return a["control.com"][:, 2] == 0.0


def controller_series(a: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """:data:`CONTROL_SERIES` of ``a`` with NaN where :func:`without_controller` (matplotlib
    draws nothing there, and the figures below skip them)."""
    none = without_controller(a)
    out = {}
    for key in CONTROL_SERIES:
        values = a[key].astype(float)  # a copy
        values[none] = np.nan
        out[key] = values
    return out


def plot(path: str | Path, out: str | Path) -> dict:
    """Draw the recording ``path`` into the PNG ``out``; returns what was drawn.

    Raises:
        RecordingError: a bad recording (the reader's errors), or one without the tick
            channels.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    a = load_arrays(path)
    if "control.t" not in a or "joints.position" not in a:
        raise RecordingError(f"{path}: no /control and /joints channels to plot")
    t = a["control.t"] - a["control.t"][0]
    c = controller_series(a)
    fig, (ax_com, ax_zmp, ax_q) = plt.subplots(1, 3, figsize=(16, 5))
    for i, axis in enumerate("xy"):
        ax_com.plot(t, c["control.com"][:, i], label=f"CoM {axis} estimate")
        ax_com.plot(t, c["control.com_desired"][:, i], "--", label=f"CoM {axis} desired")
        if a["sensors.has_truth"].any():
            ax_com.plot(t, a["sensors.com_true"][:, i], ":", label=f"CoM {axis} true")
    ax_com.set(xlabel="t [s]", ylabel="[m]", title="CoM")
    ax_com.legend(fontsize=7)
    polygon = support_polygon(a["joints.position"][0])
    closed = np.vstack([polygon, polygon[:1]])
    ax_zmp.plot(closed[:, 0], closed[:, 1], "k-", label="support polygon")
    ax_zmp.plot(c["control.zmp"][:, 0], c["control.zmp"][:, 1], ".", ms=1, label="ZMP")
    ax_zmp.plot(c["control.zmp_desired"][:, 0], c["control.zmp_desired"][:, 1], "-",
                lw=0.8, label="ZMP desired")
    ax_zmp.set(xlabel="x [m]", ylabel="y [m]", title="ZMP", aspect="equal")
    ax_zmp.legend(fontsize=7)
    err = a["joints.position"] - a["joints.target_applied"]
    legs = range(err.shape[1] - 12, err.shape[1])  # the URDF lists the 12 leg joints last
    for j in legs:
        ax_q.plot(t, np.degrees(err[:, j]), lw=0.7)
    ax_q.set(xlabel="t [s]", ylabel="q - q_target [deg]", title="leg joint tracking")
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)
    controlled = ~without_controller(a)
    return {"output": str(out), "ticks": int(len(t)), "duration_s": float(t[-1]) if len(t) else 0.0,
            "controller_from_s": float(t[controlled][0]) if controlled.any() else None,
            "zmp_min_margin_m": float(np.min(a["control.zmp_margin"][controlled]))
            if controlled.any() else None}
