"""The robustness study as a Markdown table and a PNG (matplotlib, Agg)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def table(study: dict[str, Any]) -> str:
    """One row per preset: fall rate, momentum initial / learned (mean +- std), ratio."""
    rows = ["| plant error | falls (learned) | falls (initial) | initial [kg m/s] | "
            "learned [kg m/s] | ratio |", "|---|---|---|---|---|---|"]
    for name, r in study["presets"].items():
        rows.append(f"| {name} | {r['fell_rate']:.2f} | {r['fell_rate_initial']:.2f} | "
                    f"{r['momentum_initial']:.4f} +- {r['momentum_initial_std']:.4f} | "
                    f"{r['momentum_learned']:.4f} +- {r['momentum_learned_std']:.4f} | "
                    f"{r['ratio']:.2f} |")
    return "\n".join(rows)


def figure(study: dict[str, Any], path: Path) -> Path:
    """Momentum per preset (initial and learned, std as error bars), the learned fall rate
    written over each bar; the nominal ratio 2x as a reference line on the right axis."""
    names = list(study["presets"])
    r = [study["presets"][n] for n in names]
    x = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(max(6.0, 0.75 * len(names) + 2), 4.2))
    ax.bar(x - 0.2, [p["momentum_initial"] for p in r], 0.4,
           yerr=[p["momentum_initial_std"] for p in r], label="initial (CoM held)")
    ax.bar(x + 0.2, [p["momentum_learned"] for p in r], 0.4,
           yerr=[p["momentum_learned_std"] for p in r], label="learned")
    top = max(p["momentum_learned"] + p["momentum_learned_std"] for p in r)
    for k, p in enumerate(r):
        colour = "tab:red" if p["fell_rate"] > 0 else "0.3"
        ax.text(k + 0.2, top * 1.04, f"fell {p['fell_rate']:.0%}\n{p['ratio']:.1f}x",
                ha="center", va="bottom", fontsize=7, color=colour)
    ax.set_xticks(x, names, rotation=40, ha="right", fontsize=8)
    ax.set_ylabel("ball momentum [kg m/s]")
    ax.set_ylim(0, top * 1.5)
    ax.set_title(f"{Path(study['policy']).name}: {study['runs']} runs per preset, starts "
                 f"+-{study['spread'] * 1000:.0f} mm", fontsize=9)
    ax.legend(loc="upper center", ncol=2, fontsize=8)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
