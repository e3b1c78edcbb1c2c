"""ZMP compensation and the inverted-pendulum PID on the cart-table model (no DART)."""

from __future__ import annotations

import numpy as np
import pytest

from hoapstack.wholebody.ip_pid import InvertedPendulumPid, PidGains
from hoapstack.wholebody.zmp import SupportPolygon
from hoapstack.wholebody.zmp_compensation import ZmpCompensator

DT, Z = 0.001, 0.26
W2 = 9.81 / Z


class CartTable:
    """A CoM that follows its commanded position through a critically damped servo of time
    constant ``lag`` [s]; its ZMP is the cart-table one, p = x - x'' / w^2."""

    def __init__(self, lag: float):
        self.lag, self.xc, self.x, self.v, self.p = lag, 0.0, 0.0, 0.0, 0.0

    def step(self, delta: float) -> None:
        self.xc += delta
        if self.lag == 0.0:
            acc = ((self.xc - self.x) / DT - self.v) / DT
        else:
            wn = 1.0 / self.lag
            acc = wn * wn * (self.xc - self.x) + 2 * wn * (delta / DT - self.v)
        self.v += acc * DT
        self.x += self.v * DT
        self.p = self.x - acc / W2


@pytest.mark.parametrize("lag,gain,beta", [(0.0, 1.0, 1.0), (0.0, 0.05, 1.0), (0.01, 0.05, 1.0),
                                           (0.01, 0.05, 0.25)])
def test_measured_zmp_converges_to_the_objective(lag, gain, beta):
    """ZMP compensation alone: the ZMP leaves the CoM for an objective ZMP 5 mm away and stays.

    The CoM then falls away from p_o as a pendulum; with k < 1 the commanded
    acceleration lags by dt/k, so the ZMP error is ~ (dt/k) x', small against x - p_o.
    """
    plant, comp = CartTable(lag), ZmpCompensator(DT, gain, beta)
    p_o = np.array([-0.005, 0.0])
    ratios = []
    for _ in range(300):
        d = comp.step(np.array([plant.p, 0.0]), p_o, W2, np.array([plant.x, 0.0]))
        plant.step(d[0])
        ratios.append(abs(plant.p - p_o[0]) / abs(plant.x - p_o[0]))
    assert max(ratios[100:]) < 0.2   # from 0.1 s on the ZMP sits at p_o, not under the CoM
    assert plant.x > 0.0005          # ... while the CoM falls away from p_o: a pendulum on p_o


def test_dead_beat_with_an_ideal_servo():
    """k = 1: the ZMP equals the objective one tick after the command (the derivation's claim)."""
    plant, comp = CartTable(0.0), ZmpCompensator(DT, 1.0, 1.0)
    p_o = np.array([0.003, 0.0])
    for _ in range(3):
        plant.step(comp.step(np.array([plant.p, 0.0]), p_o, W2)[0])
    assert plant.p == pytest.approx(p_o[0], abs=1e-5)


def test_gains_from_poles_satisfy_routh_hurwitz():
    """The pole-placement gains are stable; K_P < 1 is not."""
    g = PidGains.from_poles(8.0, W2)
    assert g.is_stable(W2)
    assert not PidGains(0.9, g.ki, g.kd).is_stable(W2)


def _closed_loop(gains, v_ref_fn, T=3.0, x_ref=None, k_c=4.0, polygon=None):
    """Pendulum on the objective ZMP (ideal compensation): x'' = w^2 (x - p_o)."""
    pid = InvertedPendulumPid(gains, DT)
    x = v = a = 0.0
    xs, pos = [], []
    for i in range(int(T / DT)):
        v_ref = v_ref_fn(i * DT) if x_ref is None else k_c * (x_ref - x)
        p_o = pid.step(np.array([v, 0]), np.array([a, 0]), np.array([v_ref, 0]), np.zeros(2),
                       polygon)
        a = W2 * (x - p_o[0])
        v += a * DT
        x += v * DT
        xs.append(v if x_ref is None else x)
        pos.append(p_o[0])
    return np.array(xs), np.array(pos)


def test_velocity_mode_converges_to_the_reference():
    """The PID with the derived signs drives the CoM velocity to a constant reference."""
    vs, _ = _closed_loop(PidGains.from_poles(8.0, W2), lambda t: 0.02)
    assert abs(vs[-1] - 0.02) < 1e-4


def test_wrong_sign_diverges():
    """Flipping the gains' signs (the naive PID form) makes the pendulum fall."""
    g = PidGains.from_poles(8.0, W2)
    vs, _ = _closed_loop(PidGains(-g.kp, -g.ki, -g.kd), lambda t: 0.02, T=1.0)
    assert not abs(vs[-1] - 0.02) < 1e-2


def test_position_mode_final_value_and_overshoot():
    """x' ref = K_C (x_ref - x): x reaches a 1.5 cm step with < 20 % overshoot within 2 s."""
    xs, _ = _closed_loop(PidGains.from_poles(8.0, W2), None, x_ref=0.015)
    assert abs(xs[-1] - 0.015) < 1e-4
    assert xs.max() < 0.015 * 1.2
    assert np.all(np.abs(xs[2000:] - 0.015) < 0.1 * 0.015)


def test_objective_zmp_stays_in_the_polygon():
    """A reference too fast to follow keeps p_o inside the polygon (no wind-up beyond it)."""
    poly = SupportPolygon(np.array([[-0.01, -0.05], [0.01, -0.05], [0.01, 0.05], [-0.01, 0.05]]))
    _, pos = _closed_loop(PidGains.from_poles(8.0, W2), lambda t: 0.5, T=0.5, polygon=poly)
    assert pos.max() <= 0.01 + 1e-12 and pos.min() >= -0.01 - 1e-12
