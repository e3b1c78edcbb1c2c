"""The DART-simulated HOAP-2: stance, sensors, determinism, divergence (lock-stepped, sim time)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from hoapstack.hal.dart.backend import DartBackend
from hoapstack.hal.exceptions import SimulationDiverged
from hoapstack.hal.lifecycle import State
from hoapstack.hal.types import JointCommand
from hoapstack.model import Hoap2Model
from hoapstack.runtime.loop import joint_hold

G = 9.81


@pytest.fixture(scope="module")
def model():
    return Hoap2Model()


@pytest.fixture(scope="module")
def stance(model):
    """10 s of the crouched stance under the joint hold, recorded every tick."""
    backend = DartBackend(model)
    backend.configure()
    backend.activate()
    hold = joint_hold(backend)
    rec = {k: [] for k in ("com", "contacts", "forces", "zmp", "accel", "gyro", "base")}
    frame = backend.read()
    for _ in range(10_000):
        backend.write(hold(frame))
        backend.step()
        frame = backend.read()
        corners = backend.sole_corner_positions()
        f = frame.sole_forces
        rec["com"].append(frame.truth.com)
        rec["contacts"].append(frame.truth.contacts)
        rec["forces"].append(f)
        rec["zmp"].append(f @ corners / f.sum())
        rec["accel"].append(frame.accel)
        rec["gyro"].append(frame.gyro)
        rec["base"].append(frame.truth.base_pose)
    out = {k: (v if k == "contacts" else np.array(v)) for k, v in rec.items()}
    out["backend"] = backend
    out["frame"] = frame
    return out


def test_stands_ten_seconds_with_small_com_drift(stance):
    """The joint hold keeps the crouched stance 10 s: CoM within 5 mm of its start."""
    com = stance["com"]
    drift = np.linalg.norm(com - com[0], axis=1).max()
    assert drift < 5e-3
    assert stance["base"][:, 2].min() > 0.25  # the torso stays at stance height (~0.28 m)


def test_both_soles_in_contact_throughout(stance):
    """Both feet touch the floor on every tick, and every sensor corner carries load."""
    assert all({"l_foot", "r_foot"} <= c for c in stance["contacts"])
    assert (stance["forces"] > 0.5).all()


def test_zmp_from_soles_equals_com_projection(stance):
    """Quiet stance: the ZMP from the eight sole forces is the CoM's ground projection (2 mm)."""
    err = np.linalg.norm(stance["zmp"][:, :2] - stance["com"][:, :2], axis=1)
    assert err.max() < 2e-3


def test_total_sole_force_is_weight(stance, model):
    """Quiet stance: the sole forces add up to m g within 2 %."""
    total = stance["forces"].sum(axis=1)
    weight = model.total_mass * G
    assert np.abs(total / weight - 1).max() < 0.02


def test_imu_reads_gravity_at_rest(stance):
    """At rest the accelerometer reads +g (specific force) and the gyro ~0."""
    accel = stance["accel"][100:]
    assert np.abs(np.linalg.norm(accel, axis=1) - G).max() < 0.05
    assert (accel[:, 2] > 9.7).all()  # the IMU's z is (nearly) up in the crouch
    assert np.abs(stance["gyro"][100:]).max() < 0.01


def test_frame_is_in_model_joint_order(stance, model):
    """The frame's q follows Hoap2Model.joint_names: it matches the posture joint by joint."""
    frame, backend = stance["frame"], stance["backend"]
    assert np.abs(frame.q - backend.q_start).max() < 0.005
    for name in ("r_knee", "waist", "l_shoulder_roll"):
        i = model.joint_index(name)
        assert frame.q[i] == pytest.approx(backend.simulation.robot.getDof(name).getPosition())


def test_base_pose_puts_soles_on_the_floor(stance, model):
    """Ground truth base pose + q through the model puts the sole centres at z = 0 (1 mm)."""
    frame = stance["frame"]
    base = pin.XYZQUATToSE3(frame.truth.base_pose)
    for sole in ("l_sole", "r_sole"):
        assert abs(model.frame_position(sole, frame.q, base)[2]) < 1e-3


def _wiggle(backend, ticks: int, delta: float = 0.0) -> str:
    """Drive the right arm and waist along a sine and return the final state hash."""
    backend.configure()
    backend.activate()
    q0 = np.array(backend.q_start)
    i, j = backend.model.joint_index("r_elbow"), backend.model.joint_index("waist")
    for k in range(ticks):
        q = q0.copy()
        q[i] += 0.3 * np.sin(2 * np.pi * 2.0 * k * 1e-3) + delta
        q[j] += 0.1 * np.sin(2 * np.pi * 1.0 * k * 1e-3)
        backend.write(JointCommand(q))
        backend.step()
    return backend.state_hash()


def test_identical_runs_have_identical_state_hashes(model):
    """Same config and commands give a bit-identical state, in lock-step and real-time mode."""
    a = _wiggle(DartBackend(model), 300)
    b = _wiggle(DartBackend(model, realtime=True), 300)
    c = _wiggle(DartBackend(model), 300, delta=1e-9)
    assert a == b
    assert a != c  # the hash sees a 1e-9 rad change of one command


def test_non_finite_state_raises_naming_the_joint(model):
    """A NaN in a joint velocity raises SimulationDiverged naming the joint; ERROR, then frozen."""
    backend = DartBackend(model)
    backend.configure()
    backend.activate()
    robot = backend.simulation.robot
    v = robot.getVelocities()
    v[robot.getDof("r_knee").getIndexInSkeleton()] = np.nan
    robot.setVelocities(v)
    with pytest.raises(SimulationDiverged, match="r_knee") as err:
        backend.step()
    assert err.value.what == "r_knee"
    assert backend.state is State.ERROR
    assert "r_knee" in backend.error_reason
    before = robot.getPositions()
    backend.step()  # a diverged world no longer integrates (and does not raise again)
    assert np.array_equal(robot.getPositions(), before, equal_nan=True)


def test_exploding_ball_raises_naming_the_ball(model):
    """A ball faster than max_body_speed raises SimulationDiverged naming the ball."""
    backend = DartBackend(model)
    backend.configure()
    backend.activate()
    backend.set_ball_state((0.5, 0.5, 1.0), (60.0, 0.0, 0.0))
    with pytest.raises(SimulationDiverged, match="ball"):
        backend.step()
    assert backend.state is State.ERROR
