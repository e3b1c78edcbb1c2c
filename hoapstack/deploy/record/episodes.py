"""Recording evaluation episodes (``hoapstack eval --record DIR``).

``hoapstack eval`` runs its episodes in a rollout pool (worker processes); rather than
reach into the workers, :func:`record_episodes` runs the learned policy's episodes again
in this process, each through a :class:`~.tap.RecordingTap`: the simulation is lock-stepped
and deterministic, so each is the evaluated episode (the same momentum, to the digit) and
replays to 0 (``hoapstack replay FILE --mode controller``).
"""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Any

import numpy as np

from hoapstack.deploy.record.tap import RecordingTap, recording


def _tapped(env, path: Path, stack: contextlib.ExitStack, configuration: dict,
            policy_file: Path | None = None) -> None:
    """Record ``env``'s next episode: a hook of its tick loop, made at the reset, once its
    backend and controller exist."""

    def tap(env) -> RecordingTap:
        return stack.enter_context(recording(path, env.backend, env.controller,
                                             configuration=configuration, policy=policy_file))

    env.hook_factories.append(tap)


def record_episodes(out_dir: str | Path, policy, spec, runs: int, spread: float,
                    seed: int = 1000, policy_file: Path | None = None) -> list[dict[str, Any]]:
    """Run and record the learned policy's ``runs`` episodes as ``evaluate`` draws them.

    Args:
        out_dir: directory for ``learned-<k>.mcap``.
        policy, spec: as for :func:`hoapstack.learning.evaluate.evaluate`.
        runs, spread, seed: the same as the evaluation's (the same starts).
        policy_file: the learned file ``policy`` came from (its hash in the metadata).

    Returns:
        Per episode: ``file``, ``com_offset`` [m], ``momentum`` [kg m/s], ``fell``.
    """
    from hoapstack.learning.rollout import Job, run_episode

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    # evaluate()'s starts: the same generator, seed and draw
    rng = np.random.default_rng(seed)
    offsets = rng.uniform(-spread, spread, runs) if spread > 0 else np.zeros(runs)
    files = []
    for k in range(runs):
        path = out / f"learned-{k}.mcap"
        env = spec.make()
        try:
            with contextlib.ExitStack() as stack:
                conf = {"command": "eval", "episode": k, "com_offset": float(offsets[k]),
                        "backend": env.backend_name, "backend_options": env.backend_fields}
                _tapped(env, path, stack, conf, policy_file)
                ep = run_episode(env, Job(policy, False, seed + k,
                                          {"com_offset": float(offsets[k])}))
        finally:
            env.close()
        files.append({"file": str(path), "com_offset": float(offsets[k]),
                      "momentum": float(ep.momentum), "fell": bool(ep.fell)})
    return files
