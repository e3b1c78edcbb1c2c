"""Start-up and stop as on a real robot (issue 10): the ramp, and every hand-over bumpless.

One lock-stepped DART run (simulated time) from a posture away from the stance:
ramp 2 s -> settle -> the controller takes over -> hold -> policy commands (task) ->
stale -> resume -> stale -> stop -> frozen targets -> deactivated. At each hand-over the
total sole force may change by at most 3 % of the weight between consecutive ticks,
and the servo targets by at most 0.2 mrad per tick. A second run shows today's default
start (targets := measured posture) does dip, so the bound can fail.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hoapstack.calibration import load_calibration
from hoapstack.constants import GRAVITY
from hoapstack.hal.registry import make_backend
from hoapstack.model import Hoap2Model
from hoapstack.runtime.blend import FadeIn, HoldBlend
from hoapstack.runtime.ramp import SequenceError, make_ramp, min_jerk, min_jerk_decay_integral
from hoapstack.runtime.sequence import RobotSequence, SequenceConfig
from hoapstack.wholebody.controller import Controller, StartError

MODEL = Hoap2Model()
WEIGHT = MODEL.total_mass * GRAVITY          # m g [N], ~70.2
FORCE_STEP_MAX = 0.03 * WEIGHT               # [N] per tick at a hand-over
TARGET_STEP_MAX = 2e-4                       # [rad] per tick at a hand-over (0.2 rad/s)
WINDOW = 100                                 # ticks after a hand-over that are checked
HANDOVERS = ("handover", "hold", "task", "stale", "resume", "stop", "held")
# away from the stance: legs straighter (soles stay parallel to the torso), arms lower
PERTURBATION = {"l_knee": -0.2, "r_knee": -0.2, "l_hip_pitch": 0.1, "r_hip_pitch": 0.1,
                "l_ankle_pitch": 0.1, "r_ankle_pitch": 0.1, "l_shoulder_pitch": -0.3,
                "r_shoulder_pitch": -0.3, "l_elbow": 0.2, "r_elbow": 0.2}
A = 0.01  # [m/s] the policy's CoM velocity along psi in the task


def _crouched() -> np.ndarray:
    return load_calibration(MODEL.joint_names).posture("crouched")


def _perturbed() -> tuple[float, ...]:
    q = _crouched()
    for name, dq in PERTURBATION.items():
        q[MODEL.joint_index(name)] += dq
    return tuple(q)


def _command(t: float) -> float | None:
    """The policy: nothing until 3.3 s, then +A, a gap (stale), -A, gone; two bad commands."""
    if abs(t - 3.0) < 5e-4:
        return math.nan          # refused: the robot keeps holding
    if abs(t - 3.1) < 5e-4:
        return 1.0               # beyond v_max: refused
    if 3.3 <= t < 3.8:
        return A
    if 4.2 <= t < 4.7:
        return -A
    return None


@pytest.fixture(scope="module")
def run():
    """The whole sequence, per tick: total sole force [N], applied targets [rad], torso z."""
    robot = make_backend("dart", initial_q=_perturbed())
    try:
        robot.configure()
        seq = RobotSequence(robot, SequenceConfig(ramp_time=2.0))
        seq.begin()
        forces, targets, height, contact = [], [], [], []
        k = 0
        while not seq.done and k < 8000:
            t = k * 1e-3
            if abs(t - 2.8) < 5e-4:
                seq.hold()
            if abs(t - 5.3) < 5e-4:
                seq.stop()
            applied = seq.tick(_command(t))
            frame = robot.last_frame
            forces.append(float(frame.sole_forces.sum()))
            targets.append(np.array(applied.q_target))
            height.append(float(frame.truth.base_pose[2]))
            contact.append({"l_foot", "r_foot"} <= frame.truth.contacts)
            k += 1
        yield {"seq": seq, "robot": robot, "F": np.array(forces), "q": np.array(targets),
               "z": np.array(height), "contact": np.array(contact)}
    finally:
        robot.close()


def _at(run, name: str):
    events = [e for e in run["seq"].events if e.name == name]
    assert events, f"no {name!r} event"
    return events


@pytest.mark.timeout(120)
def test_the_sequence_runs_every_phase_and_deactivates(run):
    seq = run["seq"]
    names = [e.name for e in seq.events]
    assert names == ["ramp", "settle", "handover", "hold", "task", "stale", "resume", "stale",
                     "stop", "held", "done"]
    assert seq.controller is not None and seq.controller.tripped is None
    assert seq.rejected == 2  # NaN and 1 m/s: counted, and no task started on them
    assert run["robot"].state.name == "INACTIVE"


def test_the_controller_takes_over_with_the_whole_double_support_polygon(run):
    """After the ramp the soles stand 94 x 140 mm; the start polygon is that rectangle (a
    sagged, measured posture once lost a corner to rounding noise: 5 vertices, and the ZMP
    margin at the start halved to 22 mm)."""
    polygon = run["seq"].controller.start.polygon
    x, y = polygon.vertices[:, 0], polygon.vertices[:, 1]
    area = 0.5 * abs(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))  # shoelace
    assert len(polygon.vertices) == 4
    assert area == pytest.approx(0.094 * 0.14, rel=0.02)


@pytest.mark.timeout(120)
def test_the_ramp_reaches_the_stance_without_falling(run):
    settle = _at(run, "settle")[0].tick
    q, z, crouched = run["q"], run["z"], _crouched()
    assert np.abs(q[settle] - crouched).max() < 1e-12            # targets at the stance
    assert np.abs(run["robot"].start_posture() - crouched).max() > 0.19  # started away
    assert z.min() > 0.9 * z[0]                                  # the torso never dropped
    assert run["contact"].all()                                  # both feet down throughout
    assert run["F"].min() > 0.85 * WEIGHT


@pytest.mark.timeout(120)
@pytest.mark.parametrize("name", HANDOVERS)
def test_every_handover_is_bumpless(run, name):
    """Sole force and targets change little in the WINDOW ticks from each hand-over."""
    dF = np.abs(np.diff(run["F"]))
    dq = np.abs(np.diff(run["q"], axis=0)).max(axis=1)
    for event in _at(run, name):
        w = slice(max(0, event.tick - 1), event.tick + WINDOW)
        worst_force, worst_step = dF[w].max(), dq[w].max()
        print(f"{name} t={event.t:.3f}: |dF| <= {worst_force:.3f} N, |dq_t| <= "
              f"{worst_step:.2e} rad/tick")
        assert worst_force <= FORCE_STEP_MAX, (name, worst_force)
        assert worst_step <= TARGET_STEP_MAX, (name, worst_step)


@pytest.mark.timeout(120)
def test_the_default_start_dips_and_take_over_does_not():
    """Today's first tick (targets := the sagged measured posture) drops the sole force by
    ~27 N in one tick; take_over from the targets in force keeps it within the bound."""
    worst = {}
    for mode in ("measured", "in_force"):
        robot = make_backend("dart")
        try:
            robot.configure()
            robot.activate()
            c = Controller(robot.model)
            frame = robot.read()
            forces = [float(frame.sole_forces.sum())]
            for k in range(100):
                if k == 0 and mode == "in_force":
                    command = c.take_over(frame, robot.start_posture())
                else:
                    command = c.tick(frame)
                robot.write(command)
                robot.step()
                frame = robot.read()
                forces.append(float(frame.sole_forces.sum()))
            worst[mode] = (np.abs(np.diff(forces)).max(), min(forces))
        finally:
            robot.close()
    print(f"default start: |dF| {worst['measured'][0]:.1f} N, min {worst['measured'][1]:.1f} N; "
          f"take_over: |dF| {worst['in_force'][0]:.3f} N")
    assert worst["measured"][0] > 0.2 * WEIGHT and worst["measured"][1] < 50.0
    assert worst["in_force"][0] <= FORCE_STEP_MAX


def test_take_over_refuses_bad_targets_in_one_line():
    c = Controller(MODEL)
    with pytest.raises(StartError, match="21 finite angles"):
        c.take_over(None, np.zeros(5))  # type: ignore[arg-type]
    with pytest.raises(StartError, match="21 finite angles"):
        c.take_over(None, np.full(21, np.nan))  # type: ignore[arg-type]


def test_a_ramp_too_fast_for_the_robot_is_refused_naming_the_joint():
    q0 = _crouched()
    q1 = q0.copy()
    q1[MODEL.joint_index("l_knee")] += 0.8
    with pytest.raises(SequenceError, match=r"l_knee.*at least 3\.0 s"):
        make_ramp(MODEL, q0, q1, 1.0, max_speed=0.5)
    q1[MODEL.joint_index("l_knee")] = 99.0
    with pytest.raises(SequenceError, match="l_knee.*outside its limits"):
        make_ramp(MODEL, q0, q1, 10.0, max_speed=0.5)
    ramp = make_ramp(MODEL, q0, q0 + 0.1, 2.0, max_speed=0.5)
    q_mid, v_mid = ramp.at(1.0)
    assert np.allclose(q_mid, q0 + 0.05) and np.allclose(v_mid, 1.875 * 0.1 / 2.0)
    assert np.allclose(ramp.at(0.0)[1], 0.0) and np.allclose(ramp.at(2.0)[0], q0 + 0.1)


def test_min_jerk_and_the_blends_are_continuous():
    assert min_jerk(0.0) == (0.0, 0.0, 0.0) and min_jerk(1.0) == (1.0, 0.0, 0.0)
    assert min_jerk_decay_integral(1.0) == pytest.approx(0.5)
    u, h = 0.3, 1e-6
    assert (min_jerk_decay_integral(u + h) - min_jerk_decay_integral(u)) / h == pytest.approx(
        1.0 - min_jerk(u)[0], rel=1e-4)
    v0 = np.array([0.02, 0.01])
    blend = HoldBlend(np.array([0.003, 0.0]), v0, 0.2)
    start, end = blend.at(0.0), blend.at(0.2)
    assert np.allclose(start.position, [0.003, 0.0]) and np.allclose(start.velocity, v0)
    assert np.allclose(end.position, blend.rest) and np.allclose(end.velocity, 0.0)
    assert np.allclose(blend.at(0.19999999).position, blend.rest)
    fade = FadeIn(0.2)
    assert np.allclose(fade.at(0.0, 0.05).velocity, 0.0)
    assert np.allclose(np.hypot(*fade.at(0.2, 0.05).velocity), 0.05)
