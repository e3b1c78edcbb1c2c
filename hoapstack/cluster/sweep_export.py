"""What a sweep has finished so far, in a compact form to commit (``hoapstack sweep --export``).

A sweep folder holds checkpoints, PNGs and learned files of every run (megabytes per run);
the results a document cites need only the per-episode figures. The export writes, into
a results folder:

- ``sweep.json``: the sweep (axes and settings) as its folder holds it;
- ``runs/<point>.npz``: per run, episode by episode, ``returns`` (float32), ``momentum``
  (float32, [kg m/s]) and ``fell`` (bool): about 15 kB for 2000 episodes, compressed;
- ``index.json``: the sweep's points and planned episodes; per run its condition, seed,
  episodes done of those planned, whether it is complete and, when it is, its evaluation
  figures (``result.json``'s ``figures``) and its centre-start figures (``centre``: the
  ratio and the CoM at the impact, :func:`hoapstack.learning.evaluate.centre_start`; two
  simulated episodes per run, computed once and kept by later exports);
- with ``learned``: ``learned/<condition>.npz``, each condition's median complete run's
  learned file (median by evaluated learned momentum; with an even count the lower one).

A run still training is exported up to its last checkpoint, so the export can run while
the sweep does (it only reads the sweep folder) and again later: it rewrites what it wrote.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np

from hoapstack.cluster.sweep import Settings, Sweep, SweepError, replace_settings
from hoapstack.cluster.sweep_report import write_json
from hoapstack.cluster.sweep_run import RESULT, SWEEP_FILE
from hoapstack.constants import REFERENCE_PHYSICS_DT
from hoapstack.learning.evaluate import centre_start
from hoapstack.learning.train import CHECKPOINT, Trainer, saved_config


def load_sweep(folder: Path) -> Sweep:
    """The sweep a folder's ``sweep.json`` holds (SweepError if there is none)."""
    path = Path(folder) / SWEEP_FILE
    if not path.is_file():
        raise SweepError(f"{folder}: no {SWEEP_FILE}, not a sweep folder")
    held = json.loads(path.read_text())
    # a step left out is the reference's, which every sweep before the setting trained on
    settings = {"physics_dt": REFERENCE_PHYSICS_DT} | held["settings"]
    return Sweep.make(held["axes"], replace_settings(Settings(), **settings))


def run_history(folder: Path) -> dict | None:
    """A run folder's per-episode figures (from its checkpoint), or None before the first."""
    run_dir = folder / "run"
    if not (run_dir / CHECKPOINT).is_file():
        return None
    h = Trainer(saved_config(run_dir), run_dir, resume=True).history
    return {"returns": np.asarray(h.returns, dtype=np.float32),
            "momentum": np.asarray(h.momentum, dtype=np.float32),
            "fell": np.asarray(h.fell, dtype=bool)}


def _median_run(entries: list[dict]) -> dict:
    """The complete run whose learned momentum is the (lower) median of its condition's."""
    ranked = sorted(entries, key=lambda e: e["figures"]["momentum_learned"])
    return ranked[(len(ranked) - 1) // 2]


def _kept_centres(dest: Path) -> dict[str, dict]:
    """The centre-start figures an earlier export of ``dest`` computed, by run name."""
    path = dest / "index.json"
    if not path.is_file():
        return {}
    return {r["name"]: r["centre"] for r in json.loads(path.read_text())["runs"]
            if "centre" in r}


def export(folder: Path, dest: Path, learned: bool = False,
           progress: Callable[[str], None] = lambda text: None) -> dict:
    """Write the compact results of the sweep in ``folder`` to ``dest`` (module docstring);
    the index (what was written). ``progress`` hears of each centre-start evaluation."""
    folder, dest = Path(folder), Path(dest)
    sweep = load_sweep(folder)
    kept = _kept_centres(dest)
    (dest / "runs").mkdir(parents=True, exist_ok=True)
    write_json(dest / SWEEP_FILE, json.loads((folder / SWEEP_FILE).read_text()))
    runs, total = [], 0
    for p in sweep.points():
        name = p.name(sweep.axis_names)
        run = folder / "runs" / name
        planned = sweep.config(p).episodes
        total += planned
        history = run_history(run)
        if history is None:
            continue
        entry: dict = {"name": name, "condition": p.condition(sweep.axis_names),
                       "seed": p.seed, "episodes": int(len(history["returns"])),
                       "planned": planned, "complete": (run / RESULT).is_file()}
        if entry["complete"]:
            entry["figures"] = json.loads((run / RESULT).read_text())["figures"]
            if name not in kept:
                progress(f"centre start of {name}")
                kept[name] = centre_start(run / "learned.npz", p.model_error)
            entry["centre"] = kept[name]
        np.savez_compressed(dest / "runs" / f"{name}.npz", **history)
        runs.append(entry)
    index = {"source": str(folder), "points": len(sweep.points()), "planned": total,
             "runs": runs}
    if learned:
        index["learned"] = _copy_learned(folder, dest, runs)
    write_json(dest / "index.json", index)
    return index


def _copy_learned(folder: Path, dest: Path, runs: list[dict]) -> dict[str, str]:
    """Copy each condition's median complete run's learned file; condition -> run name."""
    out: dict[str, str] = {}
    conditions = sorted({e["condition"] for e in runs if e["complete"]})
    if conditions:
        (dest / "learned").mkdir(exist_ok=True)
    for condition in conditions:
        median = _median_run([e for e in runs if e["complete"] and e["condition"] == condition])
        stem = median["name"].rsplit("_seed", 1)[0]
        shutil.copyfile(folder / "runs" / median["name"] / "learned.npz",
                        dest / "learned" / f"{stem}.npz")
        out[condition] = median["name"]
    return out
