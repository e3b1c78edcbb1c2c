"""The controller's tick as two compiled calls: what the frame says, and what to do.

The readable reference is the controller's tick with ``compiled=False``: one Python
call per step. :func:`sense` runs the same kernels as its step 1 in one call:

1. the torso placement and the CoM with its velocity in the world, feet flat
   (:func:`.estimator.flat_feet_com`);
2. the ZMP and the total sole force (:func:`.zmp.centre_of_pressure`); without
   contact (total below ``min_force``) the last ZMP is kept;
3. whether the CoM and the sole forces are all finite; if not, nothing further;
4. with contact, one sample of the CoM model error (:func:`.com_bias.quiet_sample`);
5. the ZMP's margin to the support polygon's edges (:func:`.zmp.polygon_margin`).

and :func:`balance` its steps 2-5 (:meth:`Controller._control
<hoapstack.wholebody.controller.Controller._control>`):

2. the CoM velocity reference, v_ref = x_r' + K_C (x_r - x) in position mode;
3. the objective ZMP from the inverted-pendulum PID (:func:`.ip_pid.pid_update`), with
   the commanded CoM acceleration a = (Delta r_i - Delta r_{i-1}) / dt^2;
4. the CoM displacement from ZMP compensation (:func:`.zmp_compensation.compensation_update`)
   with w^2 = g / z, and the CoM velocity command (:func:`.zmp_compensation.com_velocity_command`);
5. the fist's target (the punch, :func:`.punch.fist_target`, or its start), its velocity
   v_f = v_f,ref + K_f (x_f,ref - x_f,t), the joint velocities
   (:func:`.ik.tick_kernel.ik_tick`) and the targets, q_t += q' dt.

``tests/wholebody/test_compiled_tick.py`` holds the compiled tick to the reference.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hoapstack.constants import GRAVITY
from hoapstack.wholebody.com_bias import quiet_sample
from hoapstack.wholebody.estimator import flat_feet_com
from hoapstack.wholebody.ik.tick_kernel import ik_tick, target_positions
from hoapstack.wholebody.ip_pid import pid_update
from hoapstack.wholebody.kinematics import stack_frames
from hoapstack.wholebody.punch import fist_target
from hoapstack.wholebody.safety import chatter_step
from hoapstack.wholebody.zmp import centre_of_pressure, polygon_margin
from hoapstack.wholebody.zmp_compensation import com_velocity_command, compensation_update

MIN_FORCE = 1e-6  # [N] below this total sole force there is no contact (zmp_from_forces)


@njit(cache=True)
def all_finite(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether every element of both arrays is finite (one call for the tick's check)."""
    return bool(np.isfinite(a).all() and np.isfinite(b).all())


@njit(cache=True)
def planar_distance(x_r: np.ndarray, x: np.ndarray) -> float:
    """|x_r - x| in x-y [m] of two points, (2,) or (3,) each (x-y used)."""
    return float(np.linalg.norm(x_r[:2] - x[:2]))


@njit(cache=True)
def sense(R_bl: np.ndarray, p_l: np.ndarray, c_b: np.ndarray, J_all: np.ndarray,
          dq: np.ndarray, p_wl: np.ndarray, forces: np.ndarray, points: np.ndarray,
          normals: np.ndarray, offsets: np.ndarray, zmp: np.ndarray, bias_sums: np.ndarray,
          max_speed: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                     float, bool, bool, float]:
    """Steps 1-5 of the module docstring.

    Args:
        R_bl, p_l, c_b, J_all: the left sole's rotation (3, 3) and position (3,), the CoM
            (3,) and the stacked Jacobian (18, 21) at the measured posture, torso frame.
        dq: measured joint rates [rad/s], (21,).
        p_wl: the left sole's fixed world position [m], (3,).
        forces, points: the sole forces [N], (8,), and their ground points [m], (8, 2).
        normals, offsets: the support polygon's half-planes.
        zmp: the last ZMP [m], (2,); overwritten with this tick's when there is contact.
        bias_sums: the CoM bias estimate's running sums (2, 2), added to in place.
        max_speed: the bias estimate's quiet-stance speed [m/s].

    Returns:
        R_wb, p_wb, the CoM and its velocity (world), the total sole force, whether all
        were finite, whether a bias sample was taken, and the ZMP margin [m] (0 when not
        finite).
    """
    R_wb, p_wb, com, com_velocity = flat_feet_com(R_bl, p_l, c_b, J_all, dq, p_wl)
    p, total = centre_of_pressure(forces, points, MIN_FORCE)
    finite = all_finite(com, forces)
    sampled = False
    if not finite:
        return R_wb, p_wb, com, com_velocity, total, False, sampled, 0.0
    if total >= MIN_FORCE:
        zmp[:] = p
        sampled = quiet_sample(p, com, com_velocity, max_speed, bias_sums)
    return (R_wb, p_wb, com, com_velocity, total, True, sampled,
            polygon_margin(normals, offsets, zmp))


@njit(cache=True)
def com_error(position_mode: bool, x_r: np.ndarray, com: np.ndarray, E: np.ndarray,
              com_ref: np.ndarray) -> float:
    """|x_r - x| [m] in position mode; else the deviation from the integrated velocity
    reference, |E| (the PID's integral). The CoM reference into ``com_ref`` (2,): x_r, or
    x - E."""
    if position_mode:
        com_ref[:] = x_r
        return planar_distance(x_r, com)
    com_ref[:] = com[:2] - E
    return math.hypot(E[0], E[1])


@njit(cache=True)
def sense_tick(pin_pass: tuple, kin: tuple, frame: tuple, world: tuple, bias: tuple,
               ref: tuple, chatter: tuple) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                    np.ndarray, float, bool, bool, float,
                                                    float, float]:
    """Everything of a tick before the safety monitor, in one call: the kinematics' frames
    (:func:`.kinematics.stack_frames`), :func:`sense`, and, when the data are finite, the
    CoM error (:func:`com_error`) and the chatter step (:func:`.safety.chatter_step`).

    Args:
        pin_pass: what :meth:`.kinematics.Kinematics.pin_pass` returns.
        kin: the kinematics' J_all, x_all and H_sole, written.
        frame: the frame's q' and sole forces.
        world: the left sole's world position, the sensor points, the polygon's normals
            and offsets, and the ZMP (2,), written with contact.
        bias: the CoM bias estimate's sums (added to) and quiet speed.
        ref: (position mode, x_r, the PID's integral E, the tick state's CoM reference).
        chatter: the meter's buffers (updated) and this tick's rate.

    Returns:
        :func:`sense`'s eight results, the CoM error [m] and the chatter step's largest
        mean square (both 0 when not finite).
    """
    J_world, J_com, c_b, H_l, H_r, H_f, supports = pin_pass
    J_all, x_all, H_sole = kin
    stack_frames(J_world, J_com, c_b, H_l, H_r, H_f, supports, J_all, x_all, H_sole)
    dq, forces = frame
    p_wl, points, normals, offsets, zmp = world
    sums, max_speed = bias
    R_wb, p_wb, com, com_velocity, total, finite, sampled, margin = sense(
        H_sole[0, :3, :3], x_all[6:9], x_all[0:3], J_all, dq, p_wl,
        forces, points, normals, offsets, zmp, sums, max_speed)
    error, worst = 0.0, 0.0
    if finite:
        position_mode, x_r, E, com_ref = ref
        error = com_error(position_mode, x_r, com, E, com_ref)
        prev2, prev1, mean_square, rate = chatter
        worst = chatter_step(prev2, prev1, dq, mean_square, rate)
    return R_wb, p_wb, com, com_velocity, total, finite, sampled, margin, error, worst


@njit(cache=True)
def fist_reference(t: float, fist: tuple) -> tuple[np.ndarray, np.ndarray]:
    """The fist's target [m] and its velocity [m/s], (3,) each, torso frame, at time t [s]:
    ``fist`` = (mode, x_f,0, pre-punch point, t_raise, raise duration, t_a, p, f, return
    duration, K_f); mode 2 punches (:func:`.punch.fist_target`), 1 holds x_f,0."""
    mode, start, pre, t_raise, raise_duration, t_a, p, frequency, back, _ = fist
    if mode == 2:
        return fist_target(t, start, pre, t_raise, raise_duration, t_a, p, frequency, back)
    return start.copy(), np.zeros(3)


@njit(cache=True)
def balance(t: float, com: np.ndarray, com_velocity: np.ndarray, zmp: np.ndarray, ref: tuple,
            pid: tuple, compensation: tuple, height: tuple, fist: tuple, kin: tuple,
            ik: tuple, q_t: np.ndarray, x_t: np.ndarray, limit_counts: np.ndarray,
            record: tuple) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, int,
                                    int, bool]:
    """Steps 2-5 of the module docstring, and q_t += q' dt.

    Args:
        t: controller time [s].
        com, com_velocity, zmp: measured CoM [m], its velocity [m/s] (3,) each, world,
            and the ZMP [m] (2,).
        ref: (position mode, x_r, x_r', x_r'', K_C): the CoM reference.
        pid: (p_o, E, terms, K_P, K_I, K_D, normals, offsets, use the PID, fixed p_o): the
            PID's state (in place), gains, the polygon to keep p_o in; without the PID the
            fixed objective.
        compensation: (Delta r_i, Delta r_{i-1}) (in place), k, beta and the cap [m].
        height: (R_wb, K_z, z_0, dt): torso rotation, height gain and height, the tick.
        fist: the arm task, as :func:`fist_reference` takes it (mode 0: none).
        kin: (J_all, x_all, sole_rot, q_kin): the kinematics at the measured posture q_kin.
        ik: the IK's constants as :func:`.ik.tick_kernel.ik_tick` takes them, (S, p_l - p_r
            held, R_held^T, K, W_c^-1, W_a^-1, eps^2, lambda_max^2, mid, half, v_max).
        q_t: the targets [rad], (21,), advanced in place; x_t: the target positions (18,),
            written.
        limit_counts: the IK's per-joint lock counts, added to.
        record: the tick state's arrays to write: (p_o (2,), x_f,ref (3,), x_f measured
            (3,), q' - q'_1 (21,)).

    Returns:
        q', q'_1, J, r', s, locked, scaled (as ``ik_tick``) and whether the compensation
        was capped.
    """
    position_mode, x_r, v_r, a_r, k_com = ref
    p_o, E, terms, kp, ki, kd, normals, offsets, use_pid, fixed = pid
    delta, delta_prev, k, beta, cap = compensation
    R_wb, k_height, z_0, dt = height
    J_all, x_all, sole_rot, q_kin = kin
    S, held_rel, held_rot_T, K, w_com, w_arm, eps2, lam2_max, mid, half, v_max = ik
    objective_out, fist_out, fist_measured, arm_out = record
    target_positions(x_all, J_all, q_t, q_kin, x_t)
    omega2 = GRAVITY / max(com[2], 0.05)
    a_cmd = (delta - delta_prev) / (dt * dt)
    # x_r' + K_C (x_r - x) in position mode
    v_ref = v_r + k_com * (x_r - com[:2]) if position_mode else v_r.copy()
    if use_pid:
        objective = pid_update(p_o, E, terms, com_velocity[:2], a_cmd, v_ref, a_r, kp, ki, kd,
                               dt, normals, offsets)
    else:
        objective = fixed.copy()
    objective_out[:] = objective
    saturated = compensation_update(delta, delta_prev, zmp, objective, com[:2],
                                    k * omega2 * dt * dt, k, beta, cap)
    v_com = com_velocity_command(R_wb, delta, dt, k_height, z_0, x_t[0:3], x_t[6:9])
    arm = fist[0] > 0
    fist_ref, fist_vel = fist_reference(t, fist)
    if arm:
        fist_out[:] = fist_ref
        fist_measured[:] = x_all[3:6]
    v_fist = fist_vel + fist[-1] * (fist_ref - x_t[3:6])
    qd, q1, J, r, s, locked, scaled = ik_tick(J_all, x_t, sole_rot, q_t, S, held_rel,
                                              held_rot_T, K, w_com, w_arm, v_com, v_fist, arm,
                                              eps2, lam2_max, dt, mid, half, v_max,
                                              limit_counts)
    if arm:
        arm_out[:] = qd - q1
    else:
        arm_out[:] = 0.0
    q_t += qd * dt
    return qd, q1, J, r, s, locked, scaled, saturated


def warm_up() -> None:
    """Compile (or load from numba's cache) the readable path's checks before a controller's
    loop (:func:`sense_tick` and :func:`balance`: the controller's throwaway warm-up tick)."""
    forces = np.ones(8)
    forces.setflags(write=False)  # a sensor frame's arrays are read-only
    com = np.zeros(3)
    all_finite(com, forces)
    planar_distance(com[:2], com)
