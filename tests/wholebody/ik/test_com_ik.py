"""CoM-Jacobian redundancy resolution: Jacobians, feet held, arm task, weights, limits."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from hoapstack.wholebody.ik.com_ik import RIGHT_ARM, ComIk, IkWeights
from hoapstack.wholebody.kinematics import Kinematics

DT = 0.001


def test_kinematics_matches_the_model(model, crouched):
    """The 1 kHz kinematics agree with Hoap2Model's CoM, CoM Jacobian and sole Jacobians."""
    k = Kinematics(model)
    k.update(crouched)
    assert np.allclose(k.com, model.com(crouched))
    assert np.allclose(k.J_com, model.com_jacobian(crouched))
    assert np.allclose(k.J_sole[k.LEFT], model.frame_jacobian("l_sole", crouched))
    assert np.allclose(k.J_sole[k.RIGHT], model.frame_jacobian("r_sole", crouched))
    assert np.allclose(k.fist, model.frame_position("r_fist", crouched))


def test_jacobians_match_finite_differences(model, crouched):
    """Every column of J_C, the sole [v; w] Jacobians and J_fist equals a central difference."""
    k = Kinematics(model)
    k.update(crouched)
    J_com, J_sole, J_fist = k.J_com.copy(), k.J_sole.copy(), k.J_fist.copy()
    h = 1e-6
    for i in range(len(crouched)):
        dq = np.zeros_like(crouched)
        dq[i] = h
        k.update(crouched + dq)
        com_p, pos_p = k.com.copy(), k.sole_pos.copy()
        rot_p, fist_p = k.sole_rot.copy(), k.fist.copy()
        k.update(crouched - dq)
        assert np.allclose((com_p - k.com) / (2 * h), J_com[:, i], atol=1e-6)
        assert np.allclose((fist_p - k.fist) / (2 * h), J_fist[:, i], atol=1e-6)
        for f in (0, 1):
            assert np.allclose((pos_p[f] - k.sole_pos[f]) / (2 * h), J_sole[f, :3, i], atol=1e-6)
            w = pin.log3(rot_p[f] @ k.sole_rot[f].T) / (2 * h)  # spatial angular velocity
            assert np.allclose(w, J_sole[f, 3:, i], atol=1e-6)


def _integrate(ik, q, v_com, v_fist=None, ticks=300):
    q = q.copy()
    total = np.zeros_like(q)
    for _ in range(ticks):
        qd, _ = ik.solve(q, v_com, v_fist)
        q += qd * DT
        total += np.abs(qd) * DT
    return q, total


def test_feet_held_in_position_and_orientation(model, crouched):
    """Moving the CoM 6 mm keeps the feet's relative pose; the CoM moves over the feet as asked."""
    ik = ComIk(model)
    ik.hold_feet(crouched)
    k0 = Kinematics(model)
    k0.update(crouched)
    v = np.array([0.01, 0.015, -0.005])
    q, _ = _integrate(ik, crouched, v)
    k = Kinematics(model)
    k.update(q)
    rel0 = k0.sole_pos[0] - k0.sole_pos[1]
    assert np.allclose(k.sole_pos[0] - k.sole_pos[1], rel0, atol=1e-5)
    for f in (0, 1):
        assert np.linalg.norm(pin.log3(k.sole_rot[f] @ k0.sole_rot[f].T)) < 1e-4  # no roll/yaw
        moved = (k.com - k.sole_pos[f]) - (k0.com - k0.sole_pos[f])
        assert np.allclose(moved, v * 0.3, atol=2e-5)


def test_arm_task_in_the_null_space(model, crouched):
    """The fist follows its velocity while the CoM-over-feet task is still met exactly."""
    ik = ComIk(model)
    ik.hold_feet(crouched)
    v, v_fist = np.array([0.005, 0.0, 0.0]), np.array([0.05, 0.0, 0.05])
    qd, _ = ik.solve(crouched, v, v_fist)
    assert np.allclose(ik.J @ qd, ik.r, atol=1e-6)          # primary task untouched
    assert np.allclose(ik.kin.J_fist @ qd, v_fist, atol=1e-4)  # arm task achieved


def _share(total, model, joints):
    idx = [model.joint_index(j) for j in joints]
    return total[idx].sum() / total.sum()


def test_weights_intent(model, crouched):
    """The CoM task barely moves the right arm; the arm task barely moves the waist.

    Convention: weights are costs (large = moves less). Equal weights are the control group.
    """
    ik, flat = ComIk(model), ComIk(model, weights=IkWeights(com_right_arm=1.0, arm_waist=1.0))
    for s in (ik, flat):
        s.hold_feet(crouched)
    v = np.array([0.01, 0.01, 0.0])
    _, tot = _integrate(ik, crouched, v, ticks=100)
    _, tot_flat = _integrate(flat, crouched, v, ticks=100)
    arm_share, arm_share_flat = _share(tot, model, RIGHT_ARM), _share(tot_flat, model, RIGHT_ARM)
    assert arm_share < 0.02 and arm_share < 0.1 * arm_share_flat
    # arm task alone (CoM still): how much of the joint motion is the waist's
    v_fist = np.array([0.05, 0.0, 0.03])
    _, tot = _integrate(ik, crouched, np.zeros(3), v_fist, ticks=100)
    _, tot_flat = _integrate(flat, crouched, np.zeros(3), v_fist, ticks=100)
    waist, waist_flat = _share(tot, model, ["waist"]), _share(tot_flat, model, ["waist"])
    assert _share(tot, model, RIGHT_ARM) > 0.5  # the punch mainly uses the arm
    assert waist < waist_flat


def test_damping_near_the_straight_leg_singularity(model, crouched):
    """Knees nearly straight, a task along the singular direction: damping keeps q' bounded
    where the undamped pseudo-inverse explodes; in the crouched stance no damping acts."""
    q = crouched.copy()
    for leg in "lr":
        for j in ("hip_pitch", "knee", "ankle_pitch"):
            q[model.joint_index(f"{leg}_{j}")] *= 0.01  # knees at 0.007 rad
    speeds = {}
    for lam in (0.01, 0.0):
        ik = ComIk(model, lam_max=lam)
        ik.hold_feet(q)
        ik.prepare(q)
        JW = ik.J * ik.W.com
        _, V = np.linalg.eigh(JW @ ik.J.T)
        ik.r[:] = 0.05 * V[:, 0]  # 5 cm/s along the least reachable task direction
        qd = ik._solve_weighted(ik.W, None)
        assert ik.min_eig < ik.eps2
        speeds[lam] = np.abs(qd).max()
    assert speeds[0.01] < 5.0 and speeds[0.0] > 50.0
    ik = ComIk(model)
    ik.hold_feet(crouched)
    ik.solve(crouched, np.zeros(3), np.zeros(3))
    assert ik.min_eig > ik.eps2


def test_joint_limits_lock_and_count(model, crouched):
    """Driving the CoM far down-forward locks joints at their limits, counts them, never passes."""
    ik = ComIk(model)
    ik.hold_feet(crouched)
    q, _ = _integrate(ik, crouched, np.array([0.0, 0.0, -0.3]), ticks=800)
    assert ik.limit_counts.sum() > 0
    assert np.all(q >= model.lower - 1e-9) and np.all(q <= model.upper + 1e-9)
    locked = np.flatnonzero(ik.limit_counts)
    assert np.all(np.minimum(q[locked] - model.lower[locked], model.upper[locked] - q[locked])
                  < 0.02)  # locked joints stopped next to their limit
