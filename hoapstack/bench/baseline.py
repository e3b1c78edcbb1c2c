"""Training throughput per core, this tree beside an earlier revision (``bench train``).

Example::

    from hoapstack.bench.baseline import compare, source_tree
    out = compare(source_tree("2b8d986"), episodes=3, rounds=2)
    print(out["speedup"])

Throughput per core is episodes per core-second: the episodes of the default task a
single worker runs per second of CPU time. Both trees are timed by the same script
(:mod:`.episode_probe`) in fresh processes of this interpreter, each with its tree first
on ``PYTHONPATH`` (the dependencies are this environment's for both), alternating
this tree and the baseline ``rounds`` times so the machine's load falls on both alike.
An earlier revision is unpacked from git (``git archive``) into a cache folder once.

Per side, the figure is the median over all its timed episodes of 1 / CPU time, and

.. math::  \\mathrm{speedup} = \\frac{(\\mathrm{eps/core\\,s})_\\mathrm{this}}
                                    {(\\mathrm{eps/core\\,s})_\\mathrm{baseline}}

(the issue-12 goal is >= 2 against 2b8d986). Each tree runs on its own training step
(:mod:`.episode_probe`), or this tree on ``physics_dt`` when given. Equal returns on both
sides (to 1e-6: the revisions may sum in another order) say the same episodes were timed;
on different steps they differ.
"""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import tarfile
from pathlib import Path

import numpy as np

from hoapstack.bench import Progress
from hoapstack.constants import REFERENCE_PHYSICS_DT
from hoapstack.exceptions import HoapError

BASELINE = "2b8d986"  # the revision issue 12 measured its goals against
GOAL_SPEEDUP = 2.0
PROBE = Path(__file__).with_name("episode_probe.py")
HERE = Path(__file__).resolve().parents[2]  # the tree this module is imported from


class BaselineError(HoapError):
    """The baseline cannot be had: no git checkout, an unknown revision, a broken probe."""


def cache_folder() -> Path:
    """Where unpacked revisions are kept: $XDG_CACHE_HOME (or ~/.cache)/hoapstack/baseline."""
    root = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(root) / "hoapstack" / "baseline"


def source_tree(rev_or_path: str, repo: Path = HERE) -> Path:
    """The source tree of a git revision of ``repo`` (unpacked once), or a folder as is.

    Raises:
        BaselineError: neither a folder holding ``hoapstack/`` nor a revision of ``repo``.
    """
    path = Path(rev_or_path)
    if path.is_dir():
        if not (path / "hoapstack" / "__init__.py").is_file():
            raise BaselineError(f"baseline {rev_or_path}: a folder without hoapstack/__init__.py")
        return path.resolve()
    sha = _git(repo, "rev-parse", "--verify", "--quiet", f"{rev_or_path}^{{commit}}",
               what=f"baseline {rev_or_path!r} is no folder and no revision of {repo}").strip()
    tree = cache_folder() / sha.decode()
    if not (tree / "hoapstack" / "__init__.py").is_file():
        archive = _git(repo, "archive", "--format=tar", sha.decode(),
                       what=f"git archive {sha.decode()}")
        tree.mkdir(parents=True, exist_ok=True)
        with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
            tar.extractall(tree, filter="data")
    return tree


def _git(repo: Path, *args: str, what: str) -> bytes:
    try:
        done = subprocess.run(["git", "-C", str(repo), *args], capture_output=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired) as err:
        raise BaselineError(f"{what}: git failed ({err})") from None
    if done.returncode != 0:
        raise BaselineError(what)
    return done.stdout


def run_in_tree(tree: Path, args: list[str], what: str) -> dict:
    """``python ARGS`` with ``tree`` first on ``PYTHONPATH`` (and as the working folder), in a
    fresh process of this interpreter; the JSON object its last stdout line holds.

    Raises:
        BaselineError: the process failed (``what`` and its last stderr line named).
    """
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(tree)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
    done = subprocess.run([sys.executable, *args], cwd=tree, env=env, capture_output=True,
                          text=True)
    if done.returncode != 0:
        tail = (done.stderr.strip().splitlines() or ["no output"])[-1]
        raise BaselineError(f"{what} on {tree} failed: {tail}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def probe(tree: Path, episodes: int, physics_dt: float = 0.0) -> dict:
    """Run :mod:`.episode_probe` on ``tree`` in a fresh process; its JSON result."""
    args = ["-c", PROBE.read_text(), str(tree), str(episodes)]
    if physics_dt:
        args.append(repr(physics_dt))
    return run_in_tree(tree, args, "episode probe")


def compare(baseline: Path, episodes: int = 3, rounds: int = 2, physics_dt: float = 0.0,
            progress: Progress | None = None) -> dict:
    """Episodes per core-second of this tree and of ``baseline``, alternating (module doc)."""
    sides: dict[str, list[dict]] = {"this": [], "baseline": []}
    for _ in range(rounds):
        for name, tree in (("this", HERE), ("baseline", baseline)):
            sides[name].append(probe(tree, episodes, physics_dt if name == "this" else 0.0))
            if progress is not None:
                progress.update(1)
    out: dict = {"task": "default punch task on DART, exploring initial policy",
                 "episodes_per_side": episodes * rounds, "rounds": rounds,
                 "physics_dt": physics_dt or None, "load_average": list(os.getloadavg()),
                 "cpus": os.cpu_count()}
    for name, runs in sides.items():
        cpu = np.concatenate([r["cpu_s"] for r in runs])
        out[name] = {"tree": runs[0]["tree"], "physics_dt": runs[0].get("physics_dt"),
                     "cpu_s_per_episode": cpu.tolist(),
                     "episodes_per_core_s": float(np.median(1.0 / cpu)),
                     "returns": runs[0]["returns"]}
    out["speedup"] = out["this"]["episodes_per_core_s"] / out["baseline"]["episodes_per_core_s"]
    # on two physics steps the episodes are two simulations of the same jobs: their returns
    # differ, and the check says nothing (None)
    steps = [out[k]["physics_dt"] or REFERENCE_PHYSICS_DT for k in ("this", "baseline")]
    same_step = steps[0] == steps[1]  # 0: the tree's backend default, the 0.2 ms reference
    out["same_episodes"] = None if not same_step else all(
        np.allclose(a["returns"], b["returns"], rtol=1e-6, atol=1e-9)
        for a, b in zip(sides["this"], sides["baseline"], strict=True))
    out["goal_speedup"] = GOAL_SPEEDUP
    return out


def format_report(out: dict) -> str:
    """The comparison as three lines."""
    this, base = out["this"], out["baseline"]
    steps = [out[k]["physics_dt"] or "its default" for k in ("this", "baseline")]
    dt = f", physics step this {steps[0]}, baseline {steps[1]}"
    load = out["load_average"][0]
    return (f"training throughput per core ({out['task']}{dt}; {out['episodes_per_side']} "
            f"episodes each, {out['rounds']} alternating rounds, load {load:.2f})\n"
            f"  this tree: {this['episodes_per_core_s']:.3f} episodes per core-second\n"
            f"  baseline : {base['episodes_per_core_s']:.3f} ({base['tree']})\n"
            f"  speedup {out['speedup']:.2f}x (goal {out['goal_speedup']:.1f}x); same episodes: "
            f"{_same(out['same_episodes'])}")


def _same(same: bool | None) -> str:
    return "not comparable (two physics steps)" if same is None else str(same)
