"""The ball: free fall, the fist-ball spring-damper, energy (DART, lock-stepped, sim time)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from hoapstack.hal.dart.backend import DartBackend
from hoapstack.hal.dart.targets import BallConfig
from hoapstack.hal.types import JointCommand
from hoapstack.model import Hoap2Model

DT = 1e-3


@pytest.fixture(scope="module")
def model():
    return Hoap2Model()


def test_dropped_ball_falls_with_g(model):
    """A ball released in the air falls with g within 1 % (least-squares parabola fit)."""
    backend = DartBackend(model, ball=BallConfig(position=(0.5, 0.5, 1.0), stand=False))
    backend.configure()
    backend.activate()
    t0 = backend.read().t
    ts, zs = [], []
    for _ in range(300):
        backend.step()
        frame = backend.read()
        ts.append(frame.t - t0)
        zs.append(frame.truth.ball_position[2])
    a2, _, _ = np.polyfit(ts, zs, 2)
    assert -2 * a2 == pytest.approx(9.81, rel=0.01)
    assert "ball_floor" not in frame.truth.contacts


def _fist(model, frame) -> np.ndarray:
    return model.frame_position("r_fist", frame.q, pin.XYZQUATToSE3(frame.truth.base_pose))


def _punch_setup(model):
    """Ball on its stand where the fist passes when the right shoulder swings to 1.0 rad."""
    from hoapstack.calibration import load_calibration

    q = load_calibration(model.joint_names).posture("crouched")
    base = model.standing_base(q)
    i = model.joint_index("r_shoulder_pitch")
    qa, qb = q.copy(), q.copy()
    qa[i], qb[i] = 1.0, 0.99
    pa, pb = model.frame_position("r_fist", qa, base), model.frame_position("r_fist", qb, base)
    direction = (pb - pa) / np.linalg.norm(pb - pa)
    ball = BallConfig()
    return tuple(pa + ball.radius * direction), i


@pytest.fixture(scope="module")
def punch(model):
    """Swing the right arm forward through the ball at ~4 rad/s; record fist and ball per tick."""
    position, i = _punch_setup(model)
    config = BallConfig(position=position)
    backend = DartBackend(model, ball=config)
    backend.configure()
    backend.activate()
    q = np.array(backend.q_start)
    rec = {"t": [], "fist": [], "ball": [], "ball_v": [], "touch": []}
    for _ in range(250):
        q[i] = max(0.6, q[i] - 0.004)  # 4 rad/s, below the HAL's 5 rad/s clamp
        backend.write(JointCommand(q.copy()))
        backend.step()
        frame = backend.read()
        rec["t"].append(frame.t)
        rec["fist"].append(_fist(model, frame))
        rec["ball"].append(frame.truth.ball_position)
        rec["ball_v"].append(frame.truth.ball_velocity)
        rec["touch"].append("ball" in frame.truth.contacts)
    out = {k: np.array(v) for k, v in rec.items()}
    out["config"] = config
    return out


def test_fist_gives_ball_momentum_of_spring_damper_model(punch):
    """The ball's horizontal momentum after the punch matches an independent integration of
    F = max(0, k d + c d') along the recorded fist path (frictionless stand), within 2 %."""
    cfg, touch = punch["config"], punch["touch"]
    assert touch.any() and not touch[-1]  # the contact happened and ended
    start = int(np.argmax(touch)) - 1  # last tick before contact
    p = punch["ball"][start].copy()
    v = punch["ball_v"][start].copy()
    h = DT / 5
    for k in range(start, len(touch) - 1):
        f0, f1 = punch["fist"][k], punch["fist"][k + 1]
        z0, z1 = punch["ball"][k][2], punch["ball"][k + 1][2]
        w0, w1 = punch["ball_v"][k][2], punch["ball_v"][k + 1][2]
        v_f = (f1 - f0) / DT
        for s in range(5):
            a = s / 5
            fist = (1 - a) * f0 + a * f1
            # the vertical also feels the stand and gravity: take it as recorded
            p[2], v[2] = (1 - a) * z0 + a * z1, (1 - a) * w0 + a * w1
            d = p - fist
            dist = np.linalg.norm(d)
            force = np.zeros(3)
            if dist < cfg.radius:
                n = d / dist
                rate = -np.dot(v - v_f, n)
                force = max(0.0, cfg.stiffness * (cfg.radius - dist) + cfg.damping * rate) * n
            v[:2] += force[:2] / cfg.mass * h
            p[:2] += v[:2] * h
    sim = punch["ball_v"][-1][:2]
    assert np.linalg.norm(sim) > 0.3  # a real punch
    assert np.linalg.norm(sim - v[:2]) < 0.02 * np.linalg.norm(sim)


def _bounce(model, damping: float, speed: float, locked: bool) -> float:
    """Throw a gravity-free ball at the fist; return its speed after the bounce [m/s].

    ``locked`` fixes the whole robot in place (DART LOCKED actuators), so the fist is a
    rigid wall and the ball's energy is the contact's alone.
    """
    import dartpy as dart

    cfg = BallConfig(position=(0.3, 0.3, 0.3), stand=False, damping=damping)
    backend = DartBackend(model, ball=cfg)
    backend.configure()
    backend.activate()
    frame = backend.read()
    fist = _fist(model, frame)
    robot = backend.simulation.robot
    if locked:
        for k in range(robot.getNumJoints()):
            robot.getJoint(k).setActuatorType(dart.dynamics.ActuatorType.LOCKED)
    backend.simulation.target.body.setGravityMode(False)
    backend.set_ball_state(fist + np.array([0.03, 0.0, 0.0]), (-speed, 0.0, 0.0))
    hold = backend.hold_command()
    touched = False
    for _ in range(int(0.04 / speed / DT) + 40):
        backend.write(hold)
        backend.step()
        frame = backend.read()
        touched |= "ball" in frame.truth.contacts
    assert touched and "ball" not in frame.truth.contacts
    return float(np.linalg.norm(frame.truth.ball_velocity))


@pytest.mark.parametrize("speed", [0.5, 2.0])
def test_contact_creates_no_energy(model, speed):
    """Against a rigid fist a spring-only contact (c = 0) returns the ball's speed (1 %), the
    damper only removes speed; against the compliant arm the ball never leaves faster."""
    v_spring = _bounce(model, 0.0, speed, locked=True)
    v_damped = _bounce(model, 2.0, speed, locked=True)
    v_arm = _bounce(model, 2.0, speed, locked=False)
    assert v_spring == pytest.approx(speed, rel=0.01)
    assert v_damped < v_spring
    assert v_arm < speed
