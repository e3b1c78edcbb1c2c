"""The whole-body controller on the DART robot (lock-stepped, simulated time).

Runs are shared between assertions through module-scoped fixtures. CoM errors
use the simulator's true CoM; the controller itself only sees sensor frames.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pytest

from hoapstack.hal.dart.backend import DartBackend
from hoapstack.hal.types import SOLE_FORCE_ORDER, SensorFrame
from hoapstack.model import Hoap2Model
from hoapstack.runtime.scenario import Push, WholeBodyRun
from hoapstack.wholebody.controller import Controller, ControllerConfig
from hoapstack.wholebody.ik.com_ik import RIGHT_ARM
from hoapstack.wholebody.punch import PunchParams
from hoapstack.wholebody.references import PSI_DIR, ComReference, Sine, Step


@dataclass
class Trace:
    """What a run left behind."""

    run: WholeBodyRun
    backend: DartBackend
    q: np.ndarray            # measured joint angles per tick (n, 21)
    corners: np.ndarray      # true sole-corner positions every 10 ticks (m, 8, 3)
    both_feet: bool          # both feet touched the floor on every tick
    torso_z: np.ndarray      # true torso height per tick
    commands: np.ndarray     # q_target sent per tick

    @property
    def log(self):
        return {k: v[: self.run.n] for k, v in self.run.log.items()}


def simulate(model, duration, config=None, schedule=None, push=None,
             plant_error=(), corrupt=None, controller_model=None) -> Trace:
    """Lock-stepped run; ``corrupt(frame) -> frame`` injects faults before the controller."""
    config = config if config is not None else ControllerConfig()
    backend = DartBackend(model, plant_error=plant_error)
    backend.configure()
    backend.activate()
    run = WholeBodyRun(backend, Controller(controller_model or model, config), schedule, push,
                       capacity=int(duration * 1000) + 1)
    n = int(round(duration * 1000))
    qs, zs, cmds, corners = np.zeros((n, 21)), np.zeros(n), np.zeros((n, 21)), []
    both = True
    for k in range(n):
        frame = backend.read()
        qs[k], zs[k] = frame.q, frame.truth.base_pose[2]
        both &= {"l_foot", "r_foot"} <= frame.truth.contacts
        cmd = run(corrupt(frame) if corrupt else frame)
        cmds[k] = cmd.q_target
        backend.write(cmd)
        backend.step()
        if k % 10 == 0:
            corners.append(backend.sole_corner_positions())
    return Trace(run, backend, qs, np.array(corners), bool(both), zs, cmds)


def com_error(trace, start=0.0):
    L = trace.log
    keep = L["t"] >= start
    return np.hypot(*(L["com_true"][keep, :2] - L["com_ref"][keep]).T)


def assert_feet_flat_and_still(trace, tol=1e-3):
    c = trace.corners
    assert np.abs(c[:, :, 2]).max() < tol                       # soles flat on z = 0
    assert np.abs(c[:, :, :2] - c[0, :, :2]).max() < tol         # no stepping or sliding
    assert trace.both_feet


# -- runs -------------------------------------------------------------------------
@pytest.fixture(scope="module")
def stance(model):
    return simulate(model, 10.0)


@pytest.fixture(scope="module")
def step(model):
    return simulate(model, 2.6, schedule=Step(0.015, t0=0.5))


@pytest.fixture(scope="module")
def punch(model):
    return simulate(model, 3.0, ControllerConfig(punch=PunchParams()))


# -- tests --------------------------------------------------------------------------
def test_quiet_stance(stance):
    """10 s of quiet stance: CoM RMS error < 2 mm, ZMP >= 1 cm inside the polygon throughout."""
    err = com_error(stance)
    assert np.sqrt(np.mean(err ** 2)) < 0.002
    assert stance.log["zmp_margin"].min() >= 0.01
    assert stance.run.controller.tripped is None
    assert_feet_flat_and_still(stance)


def test_com_step_along_psi(step):
    """A 1.5 cm step along psi: < 20 % overshoot, within 10 % after 2 s, soles flat."""
    L = step.log
    origin = L["com_true"][0, :2]
    along = (L["com_true"][:, :2] - origin) @ PSI_DIR
    after = L["t"] >= 0.5
    assert along[after].max() < 1.2 * 0.015
    settled = L["t"] >= 2.5
    assert np.all(np.abs(along[settled] - 0.015) < 0.1 * 0.015)
    across = (L["com_true"][:, :2] - origin) @ np.array([-PSI_DIR[1], PSI_DIR[0]])
    assert np.abs(across).max() < 0.003  # it moved along the line
    assert_feet_flat_and_still(step)


def test_sine_tracking(model):
    """A 0.5 Hz, 1 cm sinusoid along psi is tracked with RMS error < 3 mm."""
    trace = simulate(model, 4.5, schedule=Sine(0.01, 0.5, t0=0.5))
    err = com_error(trace, start=0.5)
    assert np.sqrt(np.mean(err ** 2)) < 0.003
    amplitude = np.ptp((trace.log["com_true"][:, :2] - trace.log["com_true"][0, :2]) @ PSI_DIR)
    assert amplitude > 0.015  # it really moved (peak to peak ~2 cm)


class PolicyLike:
    """Velocity mode as the learned policy drives it: a new a [m/s] along psi every 50 ms."""

    def __init__(self, speeds):
        self.speeds = speeds

    def at(self, t, origin):
        k = int(t / 0.05)
        return ComReference.along_psi(self.speeds[k] if k < len(self.speeds) else 0.0)


def test_velocity_mode_moves_the_com_along_psi(model):
    """0.5 s at 0.02 m/s then 0.5 s at 0 (50 ms decisions): the CoM moves ~1 cm along psi, stops."""
    trace = simulate(model, 1.6, schedule=PolicyLike([0.0] * 4 + [0.02] * 10))
    L = trace.log
    origin = L["com_true"][0, :2]
    along = (L["com_true"][:, :2] - origin) @ PSI_DIR
    assert along[-1] == pytest.approx(0.010, abs=0.002)
    late = L["t"] >= 1.3
    assert np.ptp(along[late]) < 0.001  # it stopped
    k = int(np.searchsorted(L["t"], 0.45))  # midway: the integrated reference is at 5 mm
    assert along[k] == pytest.approx(0.005, abs=0.002)


@pytest.mark.parametrize("direction", ["x", "y"])
def test_push_survived_without_stepping(model, direction):
    """A 1 N s push at the torso (0.1 s) is survived: feet flat and still, CoM back within 3 mm."""
    trace = simulate(model, 3.0, push=Push(1.0, direction, t=0.5))
    assert trace.torso_z.min() > 0.9 * trace.torso_z[0]
    assert_feet_flat_and_still(trace)
    assert trace.run.controller.tripped is None
    assert com_error(trace, start=2.5).max() < 0.003
    moved = np.abs(trace.log["com_true"][:, :2] - trace.log["com_true"][0, :2]).max()
    assert moved > 0.0005  # the push did move it


def test_punch_in_the_null_space(punch):
    """The fist punches the ball while the CoM stays within 3 mm of its reference."""
    assert com_error(punch).max() < 0.003
    assert punch.run.ball_momentum() > 0.01          # the ball was hit and flew
    L = punch.log
    reach = L["fist"][:, 0].max()
    assert reach > PunchParams().pre_punch[0] + 0.035  # the fist went out
    assert punch.backend.clamp.counts.total == 0      # no HAL clamping needed
    assert_feet_flat_and_still(punch)


def _shares(q, joints, model):
    motion = np.abs(np.diff(q, axis=0)).sum(axis=0)
    idx = [model.joint_index(j) for j in joints]
    return motion[idx].sum() / motion.sum()


def test_weights_intent_in_measured_motion(model, step, punch):
    """Measured joint motion: the CoM step barely moves the right arm, the punch the waist."""
    assert _shares(step.q, RIGHT_ARM, model) < 0.03
    window = (np.arange(len(punch.q)) >= 2100) & (np.arange(len(punch.q)) < 2300)
    q = punch.q[window]
    assert _shares(q, RIGHT_ARM, model) > 0.6
    assert _shares(q, ["waist"], model) < 0.05


def test_zmp_compensation_in_isolation(model, stance):
    """Fixed objective ZMP 5 mm behind the start ZMP, no PID: the measured ZMP goes there.

    The CoM then falls away from p_o as an inverted pendulum on it, and the ZMP follows
    p_o with the loop's lag, an error ~ lag * x' that grows with the fall; it must stay
    small against the CoM's distance x - p_o (the ZMP of a still robot sits under its
    CoM: ratio 1). The step in objective rings the servos' lightly damped rocking mode
    (~5 Hz), so both are means over one 0.2 s period of that mode.
    """
    p0 = stance.log["zmp"][0]
    target = (float(p0[0] - 0.005), float(p0[1]))
    trace = simulate(model, 0.45, ControllerConfig(zmp_objective=target))
    L = trace.log
    zx, cx = L["zmp"][:, 0], L["com_true"][:, 0]
    window = np.ones(200) / 200
    z_err = np.abs(np.convolve(zx - target[0], window, mode="valid"))
    c_dist = np.convolve(cx - target[0], window, mode="valid")
    assert np.all(z_err[100:] / c_dist[100:] < 0.25)   # from 0.1 s on, ZMP at p_o
    assert abs(zx[0] - target[0]) > 0.004              # it started away from it
    assert cx[-1] - cx[0] > 0.005                      # and the CoM falls away from p_o


@pytest.mark.parametrize("error", ["tip_mass_x2", "body_com_x_plus_1cm"])
def test_balance_with_plant_errors(model, error):
    """The paper's errors in the simulated robot: the nominal controller still punches."""
    trace = simulate(model, 3.0, ControllerConfig(punch=PunchParams()), plant_error=error)
    assert trace.run.controller.tripped is None
    assert trace.log["zmp_margin"].min() > 0.005
    assert com_error(trace, start=0.5).max() < 0.005
    assert_feet_flat_and_still(trace)


@pytest.mark.parametrize("error", ["tip_mass_x2", "body_com_x_plus_1cm"])
def test_balance_with_model_errors(model, error):
    """The paper's model errors (section 6: the controller's model wrong, the robot nominal):
    the controller still punches and keeps the ZMP inside the soles. With the hand's mass
    doubled in the model the robot stands further back than it believes and the measured
    ZMP touches the toe edge for a tick at the impact (margin 0, measured): inside, not
    beyond, and at least 5 mm in for all but 1 % of the ticks."""
    wrong = Hoap2Model(error=error)
    trace = simulate(model, 3.0, ControllerConfig(punch=PunchParams()), controller_model=wrong)
    assert trace.backend.model is model  # the plant is the nominal robot
    assert trace.run.controller.tripped is None
    margin = trace.log["zmp_margin"]
    assert margin.min() > -1e-9 and np.mean(margin < 0.005) < 0.01
    assert com_error(trace, start=0.5).max() < 0.005
    assert_feet_flat_and_still(trace)


def test_safety_trips_on_a_failed_sensor_and_holds(model):
    """A sole sensor stuck at full load from 1 s: the monitor trips on the ZMP margin and holds."""
    k = SOLE_FORCE_ORDER.index("l_fsr_fl")

    def stuck(frame: SensorFrame) -> SensorFrame:
        if frame.t < 1.0:
            return frame
        f = np.zeros(8)
        f[k] = frame.sole_forces.sum()  # everything read on one toe corner: ZMP on the edge
        return replace(frame, sole_forces=f)

    trace = simulate(model, 2.0, corrupt=stuck)
    c = trace.run.controller
    assert c.tripped is not None and "ZMP margin" in c.tripped
    assert 1.0 <= c.safety.trip_time < 1.0 + 0.001 * (c.config.safety.margin_persistence + 5)
    after = np.arange(len(trace.commands)) >= int(c.safety.trip_time * 1000) + 1
    assert np.ptp(trace.commands[after], axis=0).max() == 0.0  # targets frozen: a hold
    assert trace.torso_z.min() > 0.95 * trace.torso_z[0]      # and the robot stands
    assert_feet_flat_and_still(trace)
