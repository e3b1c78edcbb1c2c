"""Evaluation: ball momentum of the initial policy (CoM held still) and of a learned one.

Both run their deterministic mode, mu(x) (the initial policy: mu = 0, the CoM
held where it started). The simulation is deterministic, so runs differ only
by their start: run k starts with the CoM offset along the psi line by a
uniform draw from [-spread, spread] seeded by k (``spread`` = 0 gives identical
runs). Momentum is the ball's mass times its largest horizontal speed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hoapstack.constants import TICK
from hoapstack.hal.registry import make_config
from hoapstack.learning.export import MalformedLearnedFile, decision_commands, load_learned
from hoapstack.learning.features import RbfFeatures
from hoapstack.learning.policy import GaussianPolicy
from hoapstack.learning.rollout import (
    EnvSpec,
    Episode,
    Job,
    PoolFactory,
    local_pool,
    run_episode,
)


@dataclass(frozen=True, slots=True)
class Evaluation:
    """Momentum [kg m/s] of both policies over the runs, and fall rates."""

    momentum_initial: np.ndarray
    momentum_learned: np.ndarray
    fell_initial: np.ndarray
    fell_learned: np.ndarray
    return_learned: np.ndarray

    def as_dict(self) -> dict:
        mi, ml = self.momentum_initial, self.momentum_learned
        return {
            "runs": int(ml.size),
            "momentum_initial": float(mi.mean()), "momentum_initial_std": float(mi.std()),
            "momentum_learned": float(ml.mean()), "momentum_learned_std": float(ml.std()),
            "ratio": float(ml.mean() / mi.mean()) if mi.mean() > 0 else float("inf"),
            "fell_rate": float(self.fell_learned.mean()),
            "fell_rate_initial": float(self.fell_initial.mean()),
            "return_learned": float(self.return_learned.mean()),
        }


def initial_policy(features: RbfFeatures) -> GaussianPolicy:
    """theta = 0: desired CoM speed 0, the CoM held still."""
    return GaussianPolicy(features)


def evaluate(policy: GaussianPolicy, spec: EnvSpec, runs: int = 5, spread: float = 0.01,
             workers: int = 1, seed: int = 1000, pool: PoolFactory = local_pool) -> Evaluation:
    """Run both policies ``runs`` times each from the same starts (on ``pool``'s executor)."""
    rng = np.random.default_rng(seed)
    offsets = rng.uniform(-spread, spread, runs) if spread > 0 else np.zeros(runs)
    init = initial_policy(policy.features)
    jobs = [Job(p, False, seed + k, {"com_offset": float(offsets[k])})
            for p in (init, policy) for k in range(runs)]
    with pool(spec, workers) as executor:
        eps = executor.run(jobs)
    first, second = eps[:runs], eps[runs:]

    def arr(episodes: list[Episode], attr: str) -> np.ndarray:
        return np.array([getattr(e, attr) for e in episodes], dtype=float)

    return Evaluation(arr(first, "momentum"), arr(second, "momentum"), arr(first, "fell"),
                      arr(second, "fell"), arr(second, "ret"))


def learned_task(path: str | Path, backend: str = "dart",
                 backend_options: dict[str, Any] | None = None,
                 model_error: object = "nominal",
                 zmp_feedback: float | None = None) -> tuple[GaussianPolicy, EnvSpec]:
    """The policy of a learned file and the task it was learned on, on ``backend``.

    Args:
        path: a learned.npz (:mod:`.export`).
        backend: the registered backend to run on.
        backend_options: its config fields (``plant_error`` perturbs the simulated robot).
        model_error: the controller's model error (:mod:`hoapstack.model_errors`).
        zmp_feedback: the controller's measured-ZMP share beta in [0, 1]; None: the
            file's (the default 0.25 for a file from before it was stored).

    Raises:
        MalformedLearnedFile: the file is not a learned policy of the punching task.
        HalError: a backend option the backend does not have or refuses.
        TaskError: a bad ``zmp_feedback``.
    """
    from hoapstack.learning.task import (  # the backend and controller: only now
        TaskError,
        check_zmp_feedback,
        env_options,
    )
    from hoapstack.model_errors import resolve

    options = dict(backend_options or {})
    make_config(backend, **options)  # a bad option fails before the file is read
    resolve(model_error)
    if zmp_feedback is not None:
        check_zmp_feedback(zmp_feedback)
    learned = load_learned(path)
    try:
        env = env_options(learned.task, model_error, options, zmp_feedback)
    except (KeyError, TypeError, TaskError) as err:
        raise MalformedLearnedFile(path, f"task_json does not describe a punching task "
                                         f"({type(err).__name__}: {err})") from err
    return learned.policy(), EnvSpec.for_backend("punch", env, backend)


def nominal_run(path: str | Path, backend: str = "dart") -> tuple[Episode, np.ndarray]:
    """The learned file's nominal run again, and the CoM velocity command of each of its ticks.

    The nominal run is the deterministic policy from the task's start (CoM offset 0), the run
    ``hoapstack eval --runs 1 --spread 0`` measures and the file's ``nominal_*`` arrays
    record. Its commands are :func:`~.export.decision_commands` on the controller's CoM
    estimate of each tick: exactly what the task applied (the file's ``nominal_command``).
    """
    policy, spec = learned_task(path, backend)
    env = spec.make()
    try:
        ep = run_episode(env, Job(policy, False, 1000, {"com_offset": 0.0}, record=True))
    finally:
        env.close()
    return ep, decision_commands(policy, ep.info["trace"]["com_x"], load_learned(path).task)


def save_initial(path: str | Path, out: str | Path, backend: str = "dart") -> Path:
    """The initial policy (theta = 0, the CoM held still) of a learned file's task, as a
    learned file of its own at ``out``: its nominal run recorded again (lock-stepped on
    ``backend``), its ``nominal_command`` zeros (mu = 0 everywhere). Deployed with
    ``--mode com-trajectory`` it replays the CoM held still, the paper's baseline."""
    from hoapstack.learning.export import save_learned

    learned = load_learned(path)
    policy, spec = learned_task(path, backend)
    init = initial_policy(policy.features)
    env = spec.make()
    try:
        ep = run_episode(env, Job(init, False, 1000, {"com_offset": 0.0}, record=True))
    finally:
        env.close()
    trace = ep.info["trace"]
    commands = decision_commands(init, trace["com_x"], learned.task)
    return save_learned(out, init, nominal_t=trace["t"], nominal_com=trace["com"],
                        nominal_q=trace["q"], nominal_q_target=trace["q_target"],
                        joint_names=trace["joint_names"], task=learned.task,
                        nominal_command=commands,
                        meta={"algo": "initial", "from": str(path),
                              "momentum_nominal": ep.momentum},
                        desc_hash=learned.description_hash)


# -- the centre start: the paper's comparison and its Fig. 8 measure -----------------------
BACK_MM = 1.0  # [mm] behind the first decision's CoM x counts as "moves back first"
SPEED_TICKS = 10  # [ticks] the forward speed at the impact: over the last 10 ms


def impact_figures(trace: dict, impact_t: float | None, t_start: float) -> dict:
    """The CoM at the first fist-ball contact ``impact_t`` [s] of a recorded trace (``t``
    (N,), ``com`` (N, 3), world): ``impact_com_x`` [m], the true CoM's forward (world x)
    displacement from where it stood at the first decision ``t_start``; ``impact_com_v``
    [m/s], its forward speed over the :data:`SPEED_TICKS` before the contact;
    ``moves_back_first``, whether it went more than :data:`BACK_MM` behind its place at
    the first decision before the contact. All None when the fist missed the ball."""
    t, x = np.asarray(trace["t"]), np.asarray(trace["com"])[:, 0]
    k0 = int(np.searchsorted(t, t_start - 1e-9))
    if impact_t is None:
        return {"impact_t": None, "impact_com_x": None, "impact_com_v": None,
                "moves_back_first": None}
    k = min(int(np.searchsorted(t, impact_t - 1e-9)), len(t) - 1)
    j = max(k - SPEED_TICKS, 0)
    behind = x[k0:k + 1] - x[k0]
    return {"impact_t": float(impact_t), "impact_com_x": float(x[k] - x[k0]),
            "impact_com_v": float((x[k] - x[j]) / ((k - j) * TICK)) if k > j else 0.0,
            "moves_back_first": bool(behind.size and behind.min() < -BACK_MM * 1e-3)}


def centre_start(path: str | Path, model_error: object = "nominal") -> dict:
    """Both policies of the learned file ``path`` once from the centre start (CoM offset 0;
    deterministic, so one run each), the controller's model wrong by ``model_error``.

    The paper compares the learned policy with keeping the CoM at its initial point, and
    describes what it learned (Fig. 8): the CoM "tends to move backward ... then accelerates
    and propels the CoM forward, achieving high velocity when its position is about 0.02 m"
    when the fist hits. Returns ``momentum_initial``, ``momentum_learned`` [kg m/s],
    ``ratio`` (inf when the still robot misses the ball), ``fell`` and
    :func:`impact_figures` of the learned run.
    """
    policy, spec = learned_task(path, model_error=model_error)
    jobs = [Job(initial_policy(policy.features), False, 0, {"com_offset": 0.0}),
            Job(policy, False, 0, {"com_offset": 0.0}, record=True)]
    with local_pool(spec, 1) as executor:
        still, learned = executor.run(jobs)
    t_start = float(learned.info["task"]["task"]["t_start"])
    ratio = learned.momentum / still.momentum if still.momentum > 0 else float("inf")
    return {"momentum_initial": still.momentum, "momentum_learned": learned.momentum,
            "ratio": ratio, "fell": learned.fell,
            **impact_figures(learned.info["trace"], learned.info.get("impact_t"), t_start)}
