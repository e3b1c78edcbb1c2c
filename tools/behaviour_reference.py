"""Record the behaviour reference: a 3 s whole-body punch and a 1 N s push on DART.

Usage::

    python tools/behaviour_reference.py tests/data/behaviour_reference.npz

The test ``tests/runtime/test_behaviour_reference.py`` runs the same scenarios and
compares: fall verdict, ball momentum, and the measured joint angles every 5th tick.
Re-record only when a change of behaviour is intended, and say so in the commit.
"""

from __future__ import annotations

import sys
from types import SimpleNamespace

import numpy as np

from hoapstack.hal.registry import make_backend
from hoapstack.runtime.loop import run_loop
from hoapstack.runtime.scenario import make_sim_controller

EVERY = 5  # keep every 5th tick's joint angles
DURATION = 3.0  # [s]


def run_scenario(**options) -> dict:
    """Run the whole-body controller on DART for 3 s; fell, ball momentum, q every 5th tick."""
    defaults = {"punch": False, "push": None, "push_dir": "x", "push_at": 1.0, "com_ref": "hold"}
    args = SimpleNamespace(duration=DURATION, model_error="nominal", **(defaults | options))
    backend = make_backend("dart")
    angles = []
    with backend:
        backend.activate()
        run = make_sim_controller(backend, args)

        def control(frame):
            angles.append(np.array(frame.q))
            return run(frame)

        result = run_loop(backend, control, DURATION)
    return {"fell": result.fell, "ball_momentum": run.summary().get("ball_momentum", np.nan),
            "q": np.array(angles)[::EVERY]}


SCENARIOS = {
    "punch": lambda: run_scenario(punch=True),
    "push": lambda: run_scenario(push=1.0),
}


def main(path: str) -> None:
    arrays = {}
    for name, scenario in SCENARIOS.items():
        run = scenario()
        arrays[f"{name}_fell"] = np.array(run["fell"])
        arrays[f"{name}_ball_momentum"] = np.array(run["ball_momentum"])
        arrays[f"{name}_q"] = run["q"]
        print(f"{name}: fell={run['fell']} ball_momentum={run['ball_momentum']:.9f}")
    np.savez_compressed(path, every=np.array(EVERY), **arrays)


if __name__ == "__main__":
    main(sys.argv[1])
