"""The simulated sole sensors and IMU against independent physics (DART, lock-stepped)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from hoapstack.constants import REFERENCE_PHYSICS_DT
from hoapstack.hal.dart.backend import DartBackend
from hoapstack.hal.types import JointCommand
from hoapstack.model import Hoap2Model


@pytest.fixture(scope="module")
def swaying():
    """The robot swings its waist and right arm; sole readings from both computations.

    On 0.2 ms steps (whatever the default): the accelerometer check compares velocity and
    position differences, which the semi-implicit integrator offsets by O(dt) (at the
    0.5 ms default the 10 ms means differ by up to 0.06 m/s^2, at 0.2 ms by < 0.05)."""
    model = Hoap2Model()
    backend = DartBackend(model, physics_dt=REFERENCE_PHYSICS_DT)
    backend.configure()
    backend.activate()
    q0 = np.array(backend.q_start)
    i, j = model.joint_index("waist"), model.joint_index("r_shoulder_pitch")
    rec = {k: [] for k in ("pose", "q", "gyro", "accel", "tick", "fast", "contacts", "zmp",
                           "cop", "com_acc")}
    sim = backend.simulation
    shape_body, alive = {}, []  # id(wrapper) is stable only while the wrapper lives
    for skel, label in ((sim.robot, None), (sim.world.getSkeleton("floor"), "floor")):
        for b in range(skel.getNumBodyNodes()):
            body = skel.getBodyNode(b)
            for node in body.getShapeNodes():
                alive.append(node)
                shape_body[id(node)] = label or body.getName()
    for k in range(400):
        q = q0.copy()
        t = k * 1e-3  # smooth starts (zero velocity), the waist kept off its lower limit
        q[i] += 0.1 * (1 - np.cos(2 * np.pi * 2.0 * t))
        q[j] -= 0.25 * (1 - np.cos(2 * np.pi * 1.5 * t))
        backend.write(JointCommand(q))
        backend.step()
        frame = backend.read()
        contacts = sim.world.getLastCollisionResult().getContacts()
        last = sim.soles.update()  # the last physics step's, as the contact list is
        rec["tick"].append(frame.sole_forces)  # the tick's mean, as the frame reports it
        rec["fast"].append(last)
        rec["contacts"].append(sim.soles.from_contacts(contacts, shape_body))
        corners = backend.sole_corner_positions()
        rec["zmp"].append(last @ corners / last.sum())
        # the contact points' own centre of pressure, straight from DART
        pts = np.array([c.point for c in contacts if shape_body.get(
            id(c.collisionObject1.getShapeFrame())) == "floor" or shape_body.get(
            id(c.collisionObject2.getShapeFrame())) == "floor"])
        fz = np.array([abs(c.force[2]) for c in contacts if shape_body.get(
            id(c.collisionObject1.getShapeFrame())) == "floor" or shape_body.get(
            id(c.collisionObject2.getShapeFrame())) == "floor"])
        rec["cop"].append(fz @ pts / fz.sum())
        rec["com_acc"].append(np.asarray(sim.robot.getCOMLinearVelocity()))  # see below
        rec["accel"].append(frame.accel)
        rec["gyro"].append(frame.gyro)
        rec["pose"].append(frame.truth.base_pose)
        rec["q"].append(frame.q)
    out = {k: np.array(v) for k, v in rec.items()}
    v = out["com_acc"]  # CoM velocity at the tick ends -> mean acceleration over each tick
    out["com_acc"] = np.zeros_like(v)
    out["com_acc"][1:] = (v[1:] - v[:-1]) / 1e-3  # [m/s^2]
    return out


def test_constraint_force_soles_equal_contact_list_soles(swaying):
    """The fast sole path (leg constraint forces) equals the one built from DART's contact list."""
    # 1 mN: the contact points sit up to 0.5 mm inside the sole, so friction adds a tiny
    # moment the on-plane reduction of the constraint forces does not see
    np.testing.assert_allclose(swaying["fast"], swaying["contacts"], atol=1e-3)
    assert np.ptp(swaying["fast"][:, 0]) > 1.0  # the sway really moves load between corners


def test_sole_zmp_is_the_contact_centre_of_pressure(swaying):
    """While swaying, the ZMP from the eight corner forces is DART's contact CoP (0.5 mm)."""
    err = np.linalg.norm(swaying["zmp"][:, :2] - swaying["cop"][:, :2], axis=1)
    assert err.max() < 5e-4


def test_sole_forces_carry_weight_plus_com_acceleration(swaying):
    """Newton: the frame's total sole force = m (g + mean CoM z acceleration) per tick (0.05 N)."""
    m = Hoap2Model().total_mass
    total = swaying["tick"].sum(axis=1)[1:]
    expected = m * (9.81 + swaying["com_acc"][1:, 2])
    assert np.abs(total - expected).max() < 0.05


def _imu_placements(swaying):
    model = Hoap2Model()
    return [model.frame_placement("imu", q, pin.XYZQUATToSE3(pose))
            for q, pose in zip(swaying["q"], swaying["pose"], strict=True)]


def test_gyro_is_the_imu_frame_rotation_rate(swaying):
    """The gyro equals the rate of the IMU frame's rotation (from the ground-truth pose through
    the model), in IMU axes: log(R_k^T R_k+1) / dt, to 2 % of the peak rate."""
    placements = _imu_placements(swaying)
    rates = np.array([pin.log3(a.rotation.T @ b.rotation) / 1e-3
                      for a, b in zip(placements[:-1], placements[1:], strict=True)])
    gyro = 0.5 * (swaying["gyro"][:-1] + swaying["gyro"][1:])  # mid-interval
    peak = np.abs(rates).max()
    assert peak > 0.2  # the sway rotates the torso
    assert np.abs(rates[1:] - gyro[1:]).max() < 0.02 * peak


def test_accelerometer_is_specific_force_of_the_imu_point(swaying):
    """The accelerometer equals R^T (p'' - g) of the IMU point (second differences of its
    ground-truth position through the model), within 0.05 m/s^2 over 10 ms averages (the
    servo's 1 kHz ringing makes single ticks differ by a sampling offset)."""
    placements = _imu_placements(swaying)
    p = np.array([x.translation for x in placements])
    acc = (p[2:] - 2 * p[1:-1] + p[:-2]) / 1e-6  # centred at tick k
    g = np.array([0.0, 0.0, -9.81])
    # the frame's reading is the mean over the tick ending at k: compare it with the
    # mean of the centred second differences at k - 1 and k
    expected = np.array([placements[k].rotation.T @ (0.5 * (acc[k - 2] + acc[k - 1]) - g)
                         for k in range(2, len(p) - 1)])
    measured = swaying["accel"][2:-1]
    kernel = np.ones(10) / 10

    def smooth(x):
        return np.array([np.convolve(x[:, i], kernel, mode="valid") for i in range(3)]).T

    assert np.abs(acc).max() > 0.3  # the IMU really accelerates
    assert np.abs(smooth(measured) - smooth(expected)).max() < 0.05
