"""The pictures of a training run, as PNG (matplotlib, Agg): the paper's Figs. 5, 6 and 8."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from hoapstack.learning.policy import GaussianPolicy  # noqa: E402


def moving_average(values, window: int = 50) -> np.ndarray:
    """Trailing mean over up to ``window`` episodes (shorter at the start)."""
    v = np.asarray(values, dtype=float)
    c = np.concatenate([[0.0], np.cumsum(v)])
    idx = np.arange(1, len(v) + 1)
    lo = np.maximum(0, idx - window)
    return (c[idx] - c[lo]) / (idx - lo)


def learning_curve(path, runs: list[list[float]], *, ylabel: str = "reward per episode",
                   title: str = "learning curve", window: int = 50,
                   baseline: float | None = None) -> Path:
    """Fig. 5: mean over runs of the ``window``-episode moving average (band: +- one std
    over the runs)."""
    n = min(len(r) for r in runs)
    curves = np.array([moving_average(r[:n], window) for r in runs])
    ep = np.arange(1, n + 1)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(ep, curves.mean(axis=0), lw=1.5, label=f"mean of {len(runs)} run(s)")
    if len(runs) > 1:
        mean, std = curves.mean(axis=0), curves.std(axis=0)
        ax.fill_between(ep, mean - std, mean + std, alpha=0.25, lw=0, label="+- 1 std")
    if baseline is not None:
        ax.axhline(baseline, color="k", ls="--", lw=1, label="initial policy")
    ax.set(xlabel="episode", ylabel=f"{ylabel}\n({window}-episode moving average)", title=title)
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def condition_curves(path, conditions: dict[str, list[list[float]]], *,
                     ylabel: str = "ball momentum [kg m/s]", title: str = "learning curves",
                     window: int = 50) -> Path:
    """Fig. 5 of a sweep: per condition, the mean over its runs of the ``window``-episode
    moving average, with a band of +- one standard deviation over the runs."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for label, runs in conditions.items():
        n = min(len(r) for r in runs)
        curves = np.array([moving_average(r[:n], window) for r in runs])
        ep = np.arange(1, n + 1)
        mean, std = curves.mean(axis=0), curves.std(axis=0)
        (line,) = ax.plot(ep, mean, lw=1.5, label=f"{label} ({len(runs)} runs)")
        ax.fill_between(ep, mean - std, mean + std, color=line.get_color(), alpha=0.2, lw=0)
    ax.set(xlabel="episode", ylabel=f"{ylabel}\n({window}-episode moving average)", title=title)
    ax.legend(loc="best", fontsize=7)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def policy_heat_map(path, policy: GaussianPolicy, com_axis, t_axis, *,
                    title: str = "learned policy mean") -> Path:
    """Fig. 6: mu(CoM x, t) [m/s] on a grid, with the RBF centres marked."""
    com_axis, t_axis = np.asarray(com_axis), np.asarray(t_axis)
    grid = np.stack(np.meshgrid(com_axis, t_axis, indexing="ij"), axis=-1).reshape(-1, 2)
    mu = np.asarray(policy.mean(grid)).reshape(len(com_axis), len(t_axis))
    lim = max(float(np.abs(mu).max()), 1e-6)
    fig, ax = plt.subplots(figsize=(6, 4))
    im = ax.pcolormesh(t_axis, com_axis * 1000, mu, cmap="RdBu_r", vmin=-lim, vmax=lim,
                       shading="auto")
    c = policy.features.centres
    ax.plot(c[:, 1], c[:, 0] * 1000, "k.", ms=2)
    fig.colorbar(im, ax=ax, label="desired CoM speed along psi [m/s]")
    ax.set(xlabel="t [s]", ylabel="CoM x [mm]", title=title)
    return _save(fig, path)


def com_trajectories(path, trajectories: list[tuple[np.ndarray, np.ndarray, str]], *,
                     t_hit: float | None = None, t_start: float | None = None,
                     title: str = "CoM from several initial offsets along psi") -> Path:
    """Fig. 8: CoM x [m] against t [s] for several runs; ``t_hit`` marks the planned impact,
    ``t_start`` the first decision (the runs settle to their offsets before it)."""
    fig, ax = plt.subplots(figsize=(9, 3.5))
    for t, x, label in trajectories:
        ax.plot(t, np.asarray(x) * 1000, lw=1.2, label=label)
    if t_start is not None:
        ax.axvline(t_start, color="0.5", ls="--", lw=1, label="first decision: offset reached")
    if t_hit is not None:
        ax.axvline(t_hit, color="k", ls=":", lw=1, label="planned impact")
    ax.set(xlabel="t [s]", ylabel="CoM x [mm]", title=title)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))  # off the curves
    ax.grid(alpha=0.3)
    return _save(fig, path)


def _save(fig, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
