"""The pilot of docs/paper_pilot.md: one paper-task episode on DART under a ZMP law, as JSON.

    python tools/paper_pilot.py --beta 1 --gain 0.01 [--sigma 0.03 --seed 1] [--start 0.01]
        [--model-error tip_mass_x2] [--t-a 3.5] [--physics-dt 0.0002] [--servo-scale 2]

The episode is the `paper` preset's (docs/learning.md) on the training step (0.5 ms) unless
``--physics-dt`` is given, with the controller's measured-ZMP share beta and the gain k of
its ZMP compensation (``hoapstack/wholebody/zmp_compensation.py``: K = k w^2 dt^2, k = 1 the
paper's K) replaced. The CoM is held still (a = 0, the initial policy's mean) or, with
``--sigma``, driven by a = N(0, sigma^2) each 50 ms decision, the actor-critic's exploration
around the initial policy. ``--servo-scale`` multiplies the simulated servos' k_p and k_d
(needs the 0.2 ms step at 2x: the explicit PD's k_d limit).

Prints one JSON line: fell, why the episode ended and when, the ball momentum, the return,
and per time window the measured ZMP's x swing (peak to peak and rms [mm], and the frequency
of its largest Fourier component [Hz]).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace

import numpy as np

from hoapstack.constants import TICK
from hoapstack.hal.dart.servo import ServoModel
from hoapstack.learning.task import PunchEnv, punch_spec

WINDOWS = ((0.2, 0.5), (0.5, 2.0), (2.0, 2.5), (2.5, 4.0))
"""[s]: the settle's hold, the decisions before the punch, the strike, after it."""


class ZmpProbe(PunchEnv):
    """The paper task, recording the controller's measured ZMP x each tick."""

    def after_tick(self) -> None:
        self.zmp_x.append((self.ticks * TICK, float(self.controller.state.zmp[0])))


def swing(t: np.ndarray, x: np.ndarray, lo: float, hi: float) -> dict | None:
    """Peak-to-peak and rms [mm] and dominant frequency [Hz] of x over lo <= t < hi."""
    seg = x[(t >= lo) & (t < hi)]
    if len(seg) <= 50:
        return None
    d = seg - seg.mean()
    spectrum = np.abs(np.fft.rfft(d))[1:]
    f = np.fft.rfftfreq(len(d), TICK)[1:]
    return {"pp_mm": round(1e3 * float(np.ptp(seg)), 2), "rms_mm": round(1e3 * float(d.std()), 2),
            "f_hz": round(float(f[np.argmax(spectrum)]), 1)}


def episode(args) -> dict:
    backend: dict = {}
    if args.physics_dt:
        backend["physics_dt"] = args.physics_dt
    if args.servo_scale != 1.0:
        s = ServoModel()
        backend["servo"] = replace(s, kp=s.kp * args.servo_scale, kd=s.kd * args.servo_scale)
    spec = punch_spec("dart", backend, task="paper", model_error=args.model_error,
                      zmp_feedback=args.beta)
    options = dict(spec.options)
    options["controller"] = replace(options["controller"], zmp_gain=args.gain)
    if args.t_a is not None:
        options["punch"] = replace(options["punch"], t_a=args.t_a)
    env = ZmpProbe(**options)
    env.zmp_x = []
    rng = np.random.default_rng(args.seed)
    env.reset(options={"com_offset": args.start})
    total, done, info = 0.0, False, {}
    while not done:
        _, r, term, trunc, info = env.step([args.sigma * rng.standard_normal()])
        total += r
        done = term or trunc
    env.close()
    t, x = np.array(env.zmp_x).T
    out = {"beta": args.beta, "k": args.gain, "sigma": args.sigma, "seed": args.seed,
           "start": args.start, "model_error": args.model_error, "t_a": options["punch"].t_a,
           "physics_dt": args.physics_dt, "servo_scale": args.servo_scale,
           "fell": info["fell"], "end": info["end_reason"], "t_end": round(float(t[-1]), 3),
           "momentum": round(info["momentum"], 4), "return": round(total, 3)}
    for lo, hi in WINDOWS:
        out[f"zmp_x_{lo}-{hi}s"] = swing(t, x, lo, hi)
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--beta", type=float, default=1.0, help="measured-ZMP share (1: the paper)")
    p.add_argument("--gain", type=float, default=1.0, help="k of K = k w^2 dt^2 (1: the paper)")
    p.add_argument("--sigma", type=float, default=0.0, help="action noise [m/s] (0: CoM held)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--start", type=float, default=0.0, help="CoM start along psi [m]")
    p.add_argument("--model-error", default="nominal")
    p.add_argument("--t-a", type=float, default=None, help="punch start [s] (preset: 2.16)")
    p.add_argument("--physics-dt", type=float, default=None, help="[s] (default 0.0005)")
    p.add_argument("--servo-scale", type=float, default=1.0, help="factor on servo k_p, k_d")
    print(json.dumps(episode(p.parse_args())), flush=True)


if __name__ == "__main__":
    main()
