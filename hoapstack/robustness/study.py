"""A learned policy under every plant error: does it stand, and does it still punch?

For each preset of :mod:`hoapstack.hal.plant_errors` the policy and the initial one (the
CoM held still) run ``runs`` times each from starts spread over +-``spread`` along psi
(:func:`hoapstack.learning.evaluate.evaluate`: the same starts for both, deterministic).
Per preset: the learned policy's fall rate, its mean ball momentum, the initial policy's,
and the ratio learned / initial (the paper's measure of what learning gained).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from hoapstack.hal.plant_errors import plant_presets, resolve_plant
from hoapstack.learning.evaluate import evaluate, learned_task

DEFAULT_SPREAD = 0.01
"""Starts over +-10 mm along psi: the training spread (issue 15)."""


@dataclass(frozen=True, slots=True)
class PresetResult:
    """One preset's figures (momentum [kg m/s])."""

    preset: str
    runs: int
    fell_rate: float
    fell_rate_initial: float
    momentum_initial: float
    momentum_initial_std: float
    momentum_learned: float
    momentum_learned_std: float
    ratio: float


def check_presets(names: Sequence[str]) -> list[str]:
    """The presets to run (all when empty), each checked: an unknown one fails here."""
    chosen = list(names) or list(plant_presets())
    for name in chosen:
        resolve_plant(name)
    return chosen


def run_preset(policy_path: Path, preset: str, runs: int, spread: float, workers: int,
               backend: str = "dart", model_error: str = "nominal") -> PresetResult:
    """The learned and the initial policy under one plant-error preset."""
    policy, spec = learned_task(policy_path, backend, {"plant_error": preset}, model_error)
    r = evaluate(policy, spec, runs, spread, workers).as_dict()
    return PresetResult(preset, r["runs"], r["fell_rate"], r["fell_rate_initial"],
                        r["momentum_initial"], r["momentum_initial_std"],
                        r["momentum_learned"], r["momentum_learned_std"], r["ratio"])


def robustness(policy_path: Path, presets: Sequence[str] = (), runs: int = 5,
               spread: float = DEFAULT_SPREAD, workers: int = 1, backend: str = "dart",
               model_error: str = "nominal",
               progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Every preset x runs (see the module docstring); JSON-able. ``progress(name)`` is
    called as each preset is done.

    Returns:
        ``{"policy", "runs", "spread", "presets": {name: PresetResult fields}}``.
    """
    chosen = check_presets(presets)
    learned_task(policy_path, backend)  # a bad file fails before the first run
    out: dict[str, Any] = {"policy": str(policy_path), "runs": runs, "spread": spread,
                           "backend": backend, "model_error": model_error, "presets": {}}
    for name in chosen:
        result = run_preset(policy_path, name, runs, spread, workers, backend, model_error)
        out["presets"][name] = asdict(result)
        if progress is not None:
            progress(name)  # done
    return out
