"""Running a sweep: one folder per point, resumable, one progress bar over all points.

``OUT/sweep.json`` holds the sweep; ``OUT/runs/<point>/`` a point's run (``run/`` with the
checkpoint and the PNGs, ``learned.npz``, and ``result.json``, written last: a point with
it is complete and is skipped when the sweep runs again; a point with a checkpoint and no
result resumes from the checkpoint). ``OUT/sweep.log`` records, one line each, which
point started, resumed, was skipped or finished. At the end :mod:`.sweep_report` writes
results.json, results.md and the averaged figures.

Several sweep processes may share one folder (on one host, or on hosts that share the
folder): a process claims a point by creating ``OUT/runs/<point>/claim`` (host and pid)
before it trains it, and skips points another live process claimed; a claim left by a
process that died on this host is taken over (the run resumes from its checkpoint). The
process that completes the last point writes the report.

The executors are shared: a point trains, exports and is evaluated on one environment,
and consecutive points with the same environment (the seeds of a condition) use the same
pool, so workers start once per condition, not once per run.
"""

from __future__ import annotations

import json
import os
import socket
import sys
import time
from dataclasses import asdict
from pathlib import Path

from tqdm import tqdm

from hoapstack.cluster.sweep import Point, Sweep, SweepError
from hoapstack.cluster.sweep_report import write_json, write_report
from hoapstack.learning.evaluate import evaluate
from hoapstack.learning.export import load_learned
from hoapstack.learning.report import finish, mean_recent
from hoapstack.learning.rollout import EnvSpec, Executor, PoolFactory
from hoapstack.learning.train import CHECKPOINT, Trainer, saved_config

SWEEP_FILE, LOG, RESULT, CLAIM = "sweep.json", "sweep.log", "result.json", "claim"
CLAIM_WRITE_S = 5.0  # a claim still unreadable after this was left by a process that died
EVAL_SPREAD = 0.01  # as `hoapstack eval`: starts drawn in +-10 mm, the training spread


class _Borrowed:
    """A shared executor handed to one user: closing it leaves it open for the next."""

    def __init__(self, pool: Executor):
        self.pool = pool

    def run(self, jobs):
        return self.pool.run(jobs)

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        pass


class SharedPools:
    """A pool factory that keeps the last ``keep`` executors open, one per environment.

    One by default: an executor is closed (on Ray: its actors' CPUs freed) before the
    next is made, so that a cluster the sweep fills is not left waiting for CPUs.
    """

    def __init__(self, factory: PoolFactory, keep: int = 1):
        self.factory, self.keep = factory, keep
        self.pools: dict[str, Executor] = {}

    def __call__(self, spec: EnvSpec, workers: int) -> Executor:
        key = f"{workers}:{spec!r}"
        if key not in self.pools:
            while len(self.pools) >= self.keep:
                self.pools.pop(next(iter(self.pools))).close()
            self.pools[key] = self.factory(spec, workers)
        else:
            self.pools[key] = self.pools.pop(key)  # most recently used last
        return _Borrowed(self.pools[key])

    def close(self) -> None:
        for pool in self.pools.values():
            pool.close()
        self.pools = {}


def _differences(held: dict, spec: dict) -> str:
    """Which axes and settings of a folder's sweep differ from this one, as "name held ->
    this" (a setting the folder lacks shows as "-")."""
    out = []
    for part in ("axes", "settings"):
        a, b = held.get(part, {}), spec.get(part, {})
        out += [f"{k} {a.get(k, '-')} -> {b.get(k, '-')}" for k in sorted(set(a) | set(b))
                if a.get(k) != b.get(k)]
    return ", ".join(out) or "another layout"


def prepare(sweep: Sweep, out: Path) -> list[tuple[Point, Path]]:
    """Write (or check) ``OUT/sweep.json``; the points and their folders."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / SWEEP_FILE
    spec = json.loads(json.dumps(sweep.as_dict()))
    if path.is_file():
        held = json.loads(path.read_text())
        if held != spec:
            raise SweepError(f"{out} holds a different sweep ({SWEEP_FILE}: "
                             f"{_differences(held, spec)}); use another --out")
    else:
        write_json(path, spec)
    points = sweep.points()
    return [(p, out / "runs" / p.name(sweep.axis_names)) for p in points]


def _log(out: Path, text: str) -> None:
    with open(out / LOG, "a") as fh:
        fh.write(f"{time.strftime('%Y-%m-%dT%H:%M:%S')} {text}\n")


def _planned(sweep: Sweep, p: Point) -> int:
    """Episodes the point's run will do (CMA-ES: whole generations)."""
    c = sweep.config(p)
    if c.algo == "cmaes":
        pop = c.cma_popsize or 17
        return c.episodes // pop * pop
    return c.episodes


def _done(folder: Path, planned: int) -> int:
    if (folder / RESULT).is_file():
        return planned
    if (folder / "run" / CHECKPOINT).is_file():
        return min(planned, len(Trainer(saved_config(folder / "run"), folder / "run",
                                        resume=True).history))
    return 0


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, another user's
        return True
    return True


def _age(path: Path) -> float:
    """Seconds since ``path`` was last written (0 if it is gone)."""
    try:
        return time.time() - path.stat().st_mtime
    except OSError:
        return 0.0


def claim(folder: Path) -> bool:
    """Claim the point in ``folder`` for this process; False if a live process holds it."""
    folder.mkdir(parents=True, exist_ok=True)
    path, me = folder / CLAIM, f"{socket.gethostname()} {os.getpid()}"
    while True:
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            try:
                host, pid = path.read_text().split()
            except (OSError, ValueError):  # being written, just released, or left unwritten
                if _age(path) > CLAIM_WRITE_S:  # by a process that died between the two
                    path.unlink(missing_ok=True)
                time.sleep(0.01)
                continue
            if f"{host} {pid}" == me:
                return True
            if host != socket.gethostname() or _alive(int(pid)):
                return False
            path.unlink(missing_ok=True)  # its process died here: take the point over
            continue
        with os.fdopen(fd, "w") as fh:
            fh.write(me)
        return True


def release(folder: Path) -> None:
    """Drop this process's claim on ``folder`` (if it holds one)."""
    path = folder / CLAIM
    try:
        if path.read_text() == f"{socket.gethostname()} {os.getpid()}":
            path.unlink()
    except OSError:
        pass


def run_point(sweep: Sweep, p: Point, folder: Path, pools: SharedPools, bar,
              stop_after: int | None) -> tuple[dict | None, int]:
    """Train (or resume), export, evaluate; the point's result (None: stopped) and batches."""
    config, run_dir = sweep.config(p), folder / "run"
    resume = (run_dir / CHECKPOINT).is_file()
    trainer = Trainer(config, run_dir, resume=resume)
    _log(folder.parents[1], f"resume {folder.name} at {trainer.done}" if resume
         else f"start {folder.name}")
    batches = [0]

    def on_batch(n: int) -> None:
        bar.update(n)
        batches[0] += 1

    trainer.train(progress=False, stop_after=stop_after, pool=pools, on_batch=on_batch)
    if not trainer.finished:
        return None, batches[0]
    from hoapstack.learning.task import evaluation_spec, training_step  # the task: only now

    s, h = sweep.settings, trainer.history
    summary = finish(folder / "learned.npz", run_dir, trainer.deterministic_policy(),
                     evaluation_spec(config.env), [h.returns], [h.momentum],
                     meta={"algo": config.algo, "seed": config.seed, "episodes": trainer.done,
                           "model_error": p.model_error, "sweep_point": folder.name,
                           "train_physics_dt": training_step(config.env),
                           "train_wall_s": h.wall_s}, workers=s.workers, starts=(0.0,),
                     pool=pools)
    # evaluated as `hoapstack eval` does (its starts, the learned file's policy), on the
    # training environment's robot and task but the reference simulation (evaluation_spec):
    # every evaluation run sets its start, so the training spread is unused, and the
    # training's workers (on a full cluster: its CPUs) serve again
    policy = load_learned(folder / "learned.npz").policy()
    ev = evaluate(policy, evaluation_spec(config.env), s.eval_runs, EVAL_SPREAD, s.workers,
                  pool=pools).as_dict()
    result = {"name": folder.name, "condition": p.condition(sweep.axis_names),
              "point": asdict(p), "episodes": trainer.done, "eval": ev,
              "figures": {"momentum_initial": ev["momentum_initial"],
                          "momentum_learned": ev["momentum_learned"], "ratio": ev["ratio"],
                          "fell_rate": ev["fell_rate"],
                          "train_momentum_50": mean_recent(h.momentum),
                          "train_fall_rate": sum(h.fell) / len(h.fell)},
              "nominal_momentum": summary["momentum_learned"], "train_wall_s": h.wall_s,
              "returns": h.returns, "momentum": h.momentum}
    write_json(folder / RESULT, result)
    _log(folder.parents[1], f"done {folder.name}")
    return result, batches[0]


def run_sweep(sweep: Sweep, out: Path, pool: PoolFactory, progress: bool = True,
              stop_after: int | None = None) -> dict | None:
    """Run every point not yet complete, then the report (None: stopped by ``stop_after``,
    a number of training batches over the whole sweep)."""
    out = Path(out)
    todo = prepare(sweep, out)
    planned = [_planned(sweep, p) for p, _ in todo]
    initial = sum(_done(folder, n) for (_, folder), n in zip(todo, planned, strict=True))
    bar = tqdm(total=sum(planned), initial=initial, disable=not progress, file=sys.stderr,
               unit="ep", desc=f"sweep of {len(todo)} runs", dynamic_ncols=True)
    pools = SharedPools(pool)
    batches = 0
    try:
        for k, (p, folder) in enumerate(todo):
            if (folder / RESULT).is_file():
                _log(out, f"skip {folder.name} (complete)")
                continue
            if not claim(folder):
                _log(out, f"skip {folder.name} (another process runs it)")
                continue
            left = None if stop_after is None else stop_after - batches
            bar.set_postfix_str(f"run {k + 1}/{len(todo)}: {folder.name}")
            try:
                result, n = run_point(sweep, p, folder, pools, bar, left)
            finally:
                release(folder)
            batches += n
            if result is None:
                return None
    finally:
        pools.close()
        bar.close()
    return _report(sweep, out, todo)


def _report(sweep: Sweep, out: Path, todo: list[tuple[Point, Path]]) -> dict:
    """The report over every point, once all are complete; else what is still running."""
    done = [folder for _, folder in todo if (folder / RESULT).is_file()]
    if len(done) < len(todo):
        pending = [folder.name for _, folder in todo if not (folder / RESULT).is_file()]
        print(f"{len(pending)} run(s) still held by another sweep process; the process "
              f"that completes the last one writes the report", file=sys.stderr)
        return {"pending": pending}
    results = [json.loads((folder / RESULT).read_text()) for folder in done]
    summary = write_report(out, sweep.as_dict(), results)
    _log(out, f"report {len(results)} runs")
    return summary
