"""The controller's compiled tick against its readable reference (``compiled=False``).

Over a DART punch driven by the reference (joints locked at their limits and the arm
part scaled to the velocity limits on some ticks), the compiled tick replaying the same
frames gives the same commands and the same internals to 1e-9 on every tick; its
kinematics equal pinocchio's frame Jacobians; and a controller built in a fresh
interpreter compiles nothing in its loop.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pinocchio as pin
import pytest

from hoapstack.hal.dart.backend import DartBackend
from hoapstack.hal.types import SensorFrame
from hoapstack.wholebody.controller import Controller, ControllerConfig
from hoapstack.wholebody.ik import tick_kernel
from hoapstack.wholebody.kinematics import Kinematics
from hoapstack.wholebody.punch import PunchParams
from hoapstack.wholebody.references import ComReference

TICKS = 2600  # through the punch's out-stroke (t_a = 2.1 s) and the impact


def internals(c: Controller) -> np.ndarray:
    """What a tick leaves behind beside its command, as one vector."""
    s, pid, ik = c.state, c.pid, c.ik
    return np.r_[s.com, s.com_velocity, s.zmp, s.zmp_objective, s.zmp_margin, s.com_error,
                 s.force_total, s.fist, s.fist_target, s.arm_velocity, pid.integral, pid.terms,
                 c.compensator.delta, ik.min_eig, ik.r, ik.target.x]


def replay(c: Controller, frames) -> tuple[np.ndarray, np.ndarray]:
    """Commands (ticks, 42) and internals of ``c`` over ``frames``."""
    commands, inside = [], []
    for frame in frames:
        command = c.tick(frame)
        commands.append(np.r_[command.q_target, command.dq_ff])
        inside.append(internals(c))
    return np.array(commands), np.array(inside)


@pytest.fixture(scope="module")
def punch_run(model):
    """Frames of a DART punch driven by the readable reference, with its commands,
    internals and the reference controller at the end."""
    backend = DartBackend()
    backend.configure()
    backend.activate()
    reference = Controller(model, ControllerConfig(punch=PunchParams()), compiled=False)
    frames, commands, inside = [], [], []
    try:
        for _ in range(TICKS):
            frame = backend.read()
            frames.append(frame)
            command = reference.tick(frame)
            commands.append(np.r_[command.q_target, command.dq_ff])
            inside.append(internals(reference))
            backend.write(command)
            backend.step()
    finally:
        backend.close()
    return frames, np.array(commands), np.array(inside), reference


def test_compiled_tick_gives_the_references_commands(model, punch_run):
    """Every tick's targets and feed-forward rates, and the tick's internals, to 1e-9;
    the same joints locked as often and the same speed scalings, over a run that has
    both."""
    frames, expected, expected_inside, reference = punch_run
    compiled = Controller(model, reference.config)
    assert compiled.compiled and not reference.compiled
    commands, inside = replay(compiled, frames)
    assert np.abs(commands - expected).max() <= 1e-9
    assert np.abs(inside - expected_inside).max() <= 1e-9
    assert reference.limit_counts.sum() > 0 and reference.ik.speed_scalings > 0
    assert np.array_equal(compiled.limit_counts, reference.limit_counts)
    assert compiled.ik.speed_scalings == reference.ik.speed_scalings
    assert compiled.com_bias.samples == reference.com_bias.samples > 0
    assert np.allclose(compiled.com_bias.sums, reference.com_bias.sums, rtol=0, atol=1e-12)
    assert compiled.tripped is None and reference.tripped is None
    # the fist really punched: it moved forwards by centimetres in the out-stroke
    fist_x = expected_inside[:, 12]  # s.fist (measured), x
    assert fist_x.max() - fist_x[1500] > 0.02


@pytest.mark.parametrize("mode", ["position", "velocity", "fixed objective"])
def test_compiled_tick_follows_each_reference_mode(model, punch_run, mode):
    """The position and velocity modes and a fixed objective ZMP (no PID) give the
    reference's commands too (the first 600 ticks of the run's frames)."""
    frames = punch_run[0][:600]
    config = ControllerConfig(zmp_objective=(0.0, 0.0)) if mode == "fixed objective" else \
        ControllerConfig()
    ref = ComReference.along_psi(0.02) if mode == "velocity" else None
    out = []
    for compiled in (True, False):
        c = Controller(model, config, compiled=compiled)
        out.append(np.array([np.r_[cmd.q_target, cmd.dq_ff]
                             for cmd in (c.tick(f, ref) for f in frames)]))
    assert np.abs(out[0] - out[1]).max() <= 1e-9


def test_non_finite_data_trip_both_alike(model, punch_run):
    """A NaN sole force trips both ticks at the same frame with the same hold."""
    frames = list(punch_run[0][:50])
    f = frames[30]
    forces = f.sole_forces.copy()
    forces[2] = np.nan
    frames[30] = SensorFrame(f.t, f.q, f.dq, forces, f.gyro, f.accel, f.health, f.truth)
    controllers = [Controller(model, compiled=c) for c in (True, False)]
    runs = [replay(c, frames)[0] for c in controllers]
    assert [c.tripped for c in controllers] == ["non-finite sensor data"] * 2
    assert np.abs(runs[0] - runs[1]).max() <= 1e-9
    for run in runs:  # held from the trip on, not moved, no feed-forward
        assert np.array_equal(run[30:, :21], np.tile(run[29, :21], (20, 1)))
        assert not run[30:, 21:].any()


def test_stacked_frame_jacobians_are_pinocchios(model):
    """Kinematics.update (frame Jacobians from the joint Jacobians, compiled) equals
    Kinematics.update_pin (pinocchio's getFrameJacobian) bit for bit."""
    rng = np.random.default_rng(3)
    fast, slow = Kinematics(model), Kinematics(model)
    for _ in range(50):
        q = rng.uniform(model.lower, model.upper)
        fast.update(q)
        slow.update_pin(q)
        assert np.array_equal(fast.J_all, slow.J_all)
        assert np.array_equal(fast.x_all, slow.x_all)
        assert np.array_equal(fast.H_sole, slow.H_sole)


def test_log3_is_pinocchios():
    """log3 equals pin.log3 to 1e-12 below pi - 1e-2, and is a logarithm near pi
    (exp3(log3(R)) = R; the sign of the axis is arbitrary at pi)."""
    rng = np.random.default_rng(4)
    for angle in (0.0, 1e-9, 1e-5, 1e-2, 0.5, 2.0, 3.1):
        for _ in range(20):
            axis = rng.normal(size=3)
            R = pin.exp3(angle * axis / np.linalg.norm(axis))
            assert np.allclose(tick_kernel.log3(R), pin.log3(R), rtol=0, atol=1e-12)
    for _ in range(20):
        axis = rng.normal(size=3)
        R = pin.exp3((np.pi - 1e-3) * axis / np.linalg.norm(axis))
        assert np.allclose(pin.exp3(tick_kernel.log3(R)), R, rtol=0, atol=1e-9)


FRESH = textwrap.dedent("""
    import numpy as np
    from numba.core.dispatcher import Dispatcher
    import hoapstack.wholebody as wb, pkgutil, importlib
    from hoapstack.calibration import load_calibration
    from hoapstack.hal.types import SensorFrame
    from hoapstack.model import Hoap2Model
    from hoapstack.wholebody.controller import Controller, ControllerConfig
    from hoapstack.wholebody.punch import PunchParams
    from hoapstack.wholebody.references import ComReference
    modules = [importlib.import_module(m.name)
               for m in pkgutil.walk_packages(wb.__path__, "hoapstack.wholebody.")]
    kernels = {f"{m.__name__}.{k}": v for m in modules for k, v in vars(m).items()
               if isinstance(v, Dispatcher)}
    model = Hoap2Model()
    q = load_calibration(model.joint_names).posture("crouched")
    forces = np.full(8, model.total_mass * 9.81 / 8)
    before = {k: len(v.signatures) for k, v in kernels.items()}
    for config, ref in ((ControllerConfig(punch=PunchParams(t_raise=0.0, raise_duration=0.05)),
                         None),
                        (ControllerConfig(fist_hold=False), ComReference.along_psi(0.01))):
        c = Controller(model, config)
        before = {k: len(v.signatures) for k, v in kernels.items()}
        for k in range(30):
            c.tick(SensorFrame(0.001 * k, q, np.zeros_like(q), forces, np.zeros(3),
                               np.array([0.0, 0.0, 9.81])), ref)
        grew = [k for k, v in kernels.items() if len(v.signatures) != before[k]]
        assert not grew, grew
    print(len(kernels))
""")


def test_a_fresh_controller_compiles_nothing_in_its_loop():
    """In a new interpreter, once a controller is built its ticks add no signature to any
    compiled kernel of hoapstack.wholebody (punch, fist hold off, velocity mode)."""
    out = subprocess.run([sys.executable, "-c", FRESH], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    assert int(out.stdout.split()[-1]) >= 20  # the kernels were found
