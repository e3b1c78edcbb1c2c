"""Does a faster simulation setting behave like the reference servo? (``hoapstack bench fidelity``)

Example::

    from hoapstack.bench.fidelity import compare, format_report
    print(format_report(compare({"physics_dt": 0.0005})))

The reference is the DART robot's explicit PD servo on 0.2 ms steps
(``REFERENCE``, today's default); a candidate is any set of DartConfig fields
(``physics_dt=0.0005``: passes; ``servo_model="implicit"``: fails). Both run the same
experiments and a candidate passes when, against the reference,

- stance under a 1 N s torso push and the whole-body punch survive as they do
  (``fell`` the same), with no safety trip the reference does not have;
- the punch's ball momentum is within 2 %;
- ``eval`` of a learned policy (examples/learned.npz by default): the learned
  policy's mean ball momentum and return within 3 %, the same fall rate;
- no chatter: the controller's :class:`~hoapstack.wholebody.safety.ChatterMeter`
  peak stays below the safety monitor's ``chatter_max`` in every run.

Torque saturations are counted too, as time at the limit (physics steps x
joints x step [s]) so that steps of different lengths compare; they are
reported, not judged. The figures are what the experiments measure; the
verdict is ``passed`` (tests/runtime/test_servo_fidelity.py holds it for the
0.5 ms explicit step, and the implicit servo's failure). What it does not see:
tests/wholebody/test_dart_wholebody.py's punch with the plant's CoM 1 cm forward reads
one tick of unloaded heels at 0.5 ms, a ZMP on the sole edge for 1 ms (DART's contact
set at rest lost the heel's points for one of the tick's two steps; sensors averaged over
five 0.2 ms steps do not show it).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hoapstack.bench import Progress
from hoapstack.constants import REFERENCE_PHYSICS_DT

MOMENTUM_TOL = 0.02  # the punch's ball momentum, relative
EVAL_TOL = 0.03  # eval's learned momentum and return, relative
DURATION = 3.0  # [s] of each scenario
SCENARIOS: dict[str, dict[str, Any]] = {"punch": {"punch": True}, "push": {"push": 1.0}}
REFERENCE = {"physics_dt": REFERENCE_PHYSICS_DT}  # the reference fidelity's DartConfig fields
LEARNED = Path(__file__).resolve().parents[2] / "examples" / "learned.npz"


def run_scenario(fields: dict[str, Any], **options: Any) -> dict:
    """The whole-body controller on DART with config ``fields`` for 3 s: fell, ball
    momentum, safety trip, chatter peak [rad/s], saturated time [s]."""
    from hoapstack.hal.dart.backend import DartBackend
    from hoapstack.runtime.controllers import ControllerOptions
    from hoapstack.runtime.loop import run_loop
    from hoapstack.runtime.scenario import make_sim_controller

    backend = DartBackend(**fields)
    with backend:
        backend.activate()
        run = make_sim_controller(backend, ControllerOptions(duration=DURATION, **options))
        result = run_loop(backend, run, DURATION)
        step = backend.config.step
        saturations = backend.torque_saturations()
    summary = run.summary()
    return {"fell": bool(result.fell), "ball_momentum": summary.get("ball_momentum"),
            "safety_trip": summary["safety_trip"],
            "chatter_peak": float(run.controller.chatter.peak),
            "saturated_s": saturations * step, "saturations": saturations}


def run_eval(fields: dict[str, Any], runs: int, policy: Path = LEARNED) -> dict:
    """``eval`` of a learned file on DART with config ``fields`` (``runs`` starts)."""
    from hoapstack.learning.evaluate import evaluate, learned_task

    learned, spec = learned_task(policy, "dart", dict(fields))
    return evaluate(learned, spec, runs).as_dict()


def measure(fields: dict[str, Any], runs: int = 2, progress: Progress | None = None) -> dict:
    """Every experiment of the module docstring with config ``fields``."""
    out: dict[str, Any] = {}
    for name, options in SCENARIOS.items():
        out[name] = run_scenario(fields, **options)
        if progress is not None:
            progress.update(1)
    out["eval"] = run_eval(fields, runs)
    if progress is not None:
        progress.update(1)
    return out


def _relative(a: float | None, b: float | None) -> float:
    if a is None or b is None or not np.isfinite([a, b]).all() or b == 0:
        return float("inf")
    return abs(a - b) / abs(b)


def verdict(candidate: dict, reference: dict, chatter_max: float) -> dict[str, bool]:
    """Each criterion of the module docstring: passed or not."""
    ok = {}
    for name in SCENARIOS:
        c, r = candidate[name], reference[name]
        ok[f"{name}_survival"] = c["fell"] == r["fell"] and c["safety_trip"] == r["safety_trip"]
        ok[f"{name}_no_chatter"] = c["chatter_peak"] < chatter_max
    ok["punch_momentum"] = _relative(candidate["punch"]["ball_momentum"],
                                     reference["punch"]["ball_momentum"]) <= MOMENTUM_TOL
    ce, re = candidate["eval"], reference["eval"]
    ok["eval_momentum"] = _relative(ce["momentum_learned"], re["momentum_learned"]) <= EVAL_TOL
    ok["eval_return"] = _relative(ce["return_learned"], re["return_learned"]) <= EVAL_TOL
    ok["eval_falls"] = ce["fell_rate"] == re["fell_rate"]
    return ok


def compare(fields: dict[str, Any], runs: int = 2, reference_fields: dict | None = None,
            progress: Progress | None = None) -> dict:
    """The candidate ``fields`` against the reference (``REFERENCE`` by default)."""
    from hoapstack.wholebody.safety import SafetyLimits

    reference_fields = REFERENCE if reference_fields is None else reference_fields
    reference = measure(reference_fields, runs, progress)
    candidate = measure(fields, runs, progress)
    ok = verdict(candidate, reference, SafetyLimits().chatter_max)
    return {"fields": fields, "reference_fields": reference_fields, "runs": runs,
            "reference": reference, "candidate": candidate, "criteria": ok,
            "passed": all(ok.values())}


def format_report(out: dict) -> str:
    """The figures of :func:`compare` as a few lines of text."""
    lines = [f"fidelity of {out['fields'] or 'the default setting'} against "
             f"{out['reference_fields'] or 'the default setting'}:"]
    for side in ("reference", "candidate"):
        m = out[side]
        p, q, e = m["punch"], m["push"], m["eval"]
        lines.append(
            f"  {side:9s} punch: fell {p['fell']}, momentum {p['ball_momentum']:.5f} kg m/s, "
            f"chatter {p['chatter_peak']:.2f} rad/s, saturated {p['saturated_s'] * 1e3:.1f} ms;"
            f" push: fell {q['fell']}, chatter {q['chatter_peak']:.2f}, saturated "
            f"{q['saturated_s'] * 1e3:.1f} ms; eval: momentum {e['momentum_learned']:.5f}, "
            f"return {e['return_learned']:.3f}, fell {e['fell_rate']:.2f}")
    failed = [k for k, v in out["criteria"].items() if not v]
    lines.append("  passed" if out["passed"] else "  FAILED: " + ", ".join(failed))
    return "\n".join(lines)
