"""The controller's compiled small-vector kernels against their numpy formulas (1e-12), and
no compilation once a controller is built."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from hoapstack.hal.types import SensorFrame
from hoapstack.wholebody import estimator, ip_pid, zmp, zmp_compensation
from hoapstack.wholebody.controller import (
    Controller,
    ControllerConfig,
    all_finite,
    com_velocity_command,
)
from hoapstack.wholebody.ik import kernels
from hoapstack.wholebody.punch import PunchParams
from hoapstack.wholebody.tick.kernels import planar_distance

RNG = np.random.default_rng(11)


def _close(actual, expected) -> bool:
    """Equal to 1e-12 of the reference's largest element (or 1e-12 absolute)."""
    scale = max(float(np.abs(expected).max()), 1.0)
    return bool(np.allclose(actual, expected, rtol=0.0, atol=1e-12 * scale))


def test_flat_feet_com_is_the_numpy_formula():
    """p_wb = p_wl - R_wb p_l, c = R_wb (c_b - p_l) + p_wl,
    c' = R_wb [(J_C - J_l,v) q' + (c_b - p_l) x J_l,w q']."""
    for _ in range(20):
        R_bl = pin.exp3(RNG.normal(size=3))
        p_l, c_b, p_wl = RNG.normal(size=3), RNG.normal(size=3), RNG.normal(size=3)
        J_all, dq = RNG.normal(size=(18, 21)), RNG.normal(size=21)
        R_wb, p_wb, com, com_velocity = estimator.flat_feet_com(R_bl, p_l, c_b, J_all, dq,
                                                                p_wl)
        c_rel = c_b - p_l
        v = J_all @ dq
        assert _close(R_wb, R_bl.T)
        assert _close(p_wb, p_wl - R_bl.T @ p_l)
        assert _close(com, R_bl.T @ c_rel + p_wl)
        assert _close(com_velocity, R_bl.T @ ((v[0:3] - v[6:9]) + pin.skew(c_rel) @ v[9:12]))


def test_zmp_kernels_are_the_numpy_formulas():
    """p = sum f_i s_i / sum f_i (negative readings as 0) and min_k (b_k - n_k . p)."""
    points = RNG.normal(size=(8, 2))
    normals, offsets = RNG.normal(size=(5, 2)), RNG.normal(size=5)
    for _ in range(20):
        f = RNG.normal(3.0, 4.0, size=8)
        p, total = zmp.centre_of_pressure(f, points, 1e-6)
        f_pos = np.maximum(f, 0.0)
        assert total == pytest.approx(f_pos.sum(), rel=1e-12)
        assert _close(p, (f_pos @ points) / f_pos.sum())
        x = RNG.normal(size=3)
        assert zmp.polygon_margin(normals, offsets, x) == pytest.approx(
            (offsets - normals @ x[:2]).min(), rel=1e-12, abs=1e-12)
    p, total = zmp.centre_of_pressure(-np.ones(8), points, 1e-6)
    assert total == 0.0 and np.array_equal(p, np.zeros(2))


def test_pid_step_is_the_numpy_formula():
    """E_{i+1} = E_i + e dt, p_o,i+1 = p_o,i + dt [K_P e + K_I E_{i+1} + K_D (v' - v'_ref)]."""
    kp, ki, kd, dt = 1.7, 2.3, 0.9, 1e-3
    for _ in range(20):
        p_o, E, v, a, v_ref, a_ref = RNG.normal(size=(6, 2))
        terms = np.full(6, np.nan)
        E_next, p_next = ip_pid.pid_step(p_o, E, v, a, v_ref, a_ref, kp, ki, kd, dt, terms)
        e = v - v_ref
        assert _close(E_next, E + e * dt)
        assert _close(p_next, p_o + dt * (kp * e + ki * (E + e * dt) + kd * (a - a_ref)))
        P, I, D = terms.reshape(3, 2)  # noqa: E741
        assert _close(P, kp * e) and _close(I, ki * (E + e * dt)) and _close(D, kd * (a - a_ref))
        assert np.array_equal(p_next, p_o + dt * (P + I + D))  # the terms are what was summed


@pytest.mark.parametrize("beta", [0.25, 1.0])
def test_compensation_step_is_the_numpy_formula(beta):
    """Delta r_{i+1} = Delta r_i + a dt^2 + k beta K (p - p_o) + (1 - beta) [k K (x - p_o)
    - k a dt^2], capped in length; the flag says when the cap applied."""
    K, k = 0.03, 0.05
    for cap in (1.0, 1e-3):
        delta, prev, p, p_o, x = RNG.normal(size=(5, 2)) * 1e-2
        out, saturated = zmp_compensation.compensation_step(delta, prev, p, p_o, x, K, k, beta,
                                                            cap)
        acc = delta - prev
        ref = delta + acc + beta * K * (p - p_o) + (1.0 - beta) * (K * (x - p_o) - k * acc)
        length = math.hypot(*ref)
        assert saturated == (length > cap)
        assert _close(out, ref * cap / length if length > cap else ref)


def test_ik_kernels_are_the_numpy_formulas():
    """r' = [v_C - e_p; v_C + e_p; -K e_r; -K e_l] and the one-call solve equals the two
    halves."""
    K = 20.0
    for _ in range(10):
        v_com, held_rel, e_r, e_l = RNG.normal(size=(4, 3))
        sole_pos = RNG.normal(size=(2, 3))
        e_p = 0.5 * K * ((sole_pos[0] - sole_pos[1]) - held_rel)
        r = kernels.task_velocity(v_com, sole_pos, held_rel, e_r, e_l, K)
        assert _close(r, np.concatenate([v_com - e_p, v_com + e_p, -K * e_r, -K * e_l]))
        J, J_a = RNG.normal(size=(12, 21)), RNG.normal(size=(3, 21))
        w, w_a, v_fist = RNG.uniform(0.01, 1, 21), RNG.uniform(0.3, 1, 21), RNG.normal(size=3)
        q1, qd, s = kernels.arm_solve(J, r, w, J_a, w_a, v_fist, 1e-4, 1e-4)
        J_pinv, ref_q1, ref_s = kernels.primary_solve(J, r, w, 1e-4, 1e-4)
        assert _close(q1, ref_q1) and s == ref_s
        assert _close(qd, kernels.null_space_solve(J, J_pinv, q1, J_a, w_a, v_fist, 1e-4, 1e-4))


def test_limit_kernels_are_the_numpy_formulas():
    """Outward in the band: |q + q' dt - mid| > half and (q + q' dt - mid) q' > 0; the speed
    fit: q'_1 + s N k, s the largest in [0, 1] keeping every joint over its limit within."""
    mid, half, v_max = np.zeros(21), np.full(21, 1.0), np.full(21, 2.0)
    for _ in range(20):
        q, qd, q1 = RNG.normal(size=21), RNG.normal(size=21) * 2.0, RNG.normal(size=21)
        out, any_out = kernels.outward(q, qd, 0.1, mid, half)
        off = q + qd * 0.1 - mid
        ref = (np.abs(off) > half) & (off * qd > 0)
        assert np.array_equal(out, ref) and any_out == ref.any()
        fitted, scaled = kernels.fit_speed(q1, qd, v_max)
        over = np.abs(qd) > v_max
        assert scaled == over.any()
        if scaled:
            arm = qd - q1
            i = over & (arm != 0.0)
            s_i = (np.sign(arm[i]) * v_max[i] - q1[i]) / arm[i]
            s = min(1.0, max(0.0, float(s_i.min()))) if s_i.size else 1.0
            assert _close(fitted, q1 + s * arm)
        else:
            assert np.array_equal(fitted, qd)


def test_com_velocity_command_is_the_numpy_formula():
    """v_C = R_wb^T [Delta r / dt; K_z (z_0 - e_z . R_wb (c_t - p_l,t))]."""
    for _ in range(10):
        R_wb, delta = pin.exp3(RNG.normal(size=3)), RNG.normal(size=2) * 1e-4
        com_t, sole_t = RNG.normal(size=3), RNG.normal(size=3)
        v = com_velocity_command(R_wb, delta, 1e-3, 10.0, 0.2, com_t, sole_t)
        z = R_wb[2] @ (com_t - sole_t)
        assert _close(v, R_wb.T @ np.array([delta[0] / 1e-3, delta[1] / 1e-3, 10.0 * (0.2 - z)]))


def test_the_tick_checks_are_the_numpy_ones():
    """all_finite is np.isfinite(...).all() of both; planar_distance is |x_r - x| in x-y."""
    a, b = RNG.normal(size=3), RNG.normal(size=8)
    assert all_finite(a, b)
    for bad in (np.nan, np.inf, -np.inf):
        c = b.copy()
        c[3] = bad
        assert not all_finite(a, c) and not all_finite(c, a)
    x_r, x = RNG.normal(size=2), RNG.normal(size=3)
    assert planar_distance(x_r, x) == pytest.approx(math.hypot(*(x_r - x[:2])), rel=1e-12)


def test_a_built_controller_compiles_nothing_in_its_loop(model, crouched):
    """Every kernel's signatures are compiled by the constructors: ticks add none."""
    c = Controller(model, ControllerConfig(punch=PunchParams(t_raise=0.0, raise_duration=0.05)))
    compiled = [estimator.flat_feet_com, ip_pid.pid_step, zmp.polygon_margin,
                zmp.centre_of_pressure, zmp_compensation.compensation_step, kernels.primary_solve,
                kernels.null_space_solve, kernels.arm_solve, kernels.task_velocity,
                com_velocity_command, kernels.outward, kernels.fit_speed, all_finite,
                planar_distance]
    before = [len(f.signatures) for f in compiled]
    forces = np.full(8, 7.16 * 9.81 / 8)
    for k in range(30):
        c.tick(SensorFrame(0.001 * k, crouched, np.zeros_like(crouched), forces, np.zeros(3),
                           np.array([0.0, 0.0, 9.81])))
    assert [len(f.signatures) for f in compiled] == before
