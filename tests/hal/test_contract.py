"""The backend contract, one suite over every backend: mock, DART, and hoap2 (serial).

The hoap2 backend runs against the emulator in a child process on a real
pseudo-terminal (one emulator for the module, stopped at its end whatever
happens). The emulated device outlives each backend built on it, so after every
test its joints are driven back to the posture the emulator started in.

Where a backend cannot do something (a real robot has no ground truth) the test
asks the backend and skips with the reason, never by the backend's name.
"""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest

from hoapstack.hal import (
    Backend,
    BackendConfig,
    CommandError,
    HalError,
    Health,
    JointCommand,
    LifecycleError,
    State,
    UnknownBackend,
)
from hoapstack.hal.emulator.process import EmulatorProcess
from hoapstack.hal.registry import backend_class, make_backend, names
from hoapstack.hal.types import SOLE_FORCE_ORDER
from hoapstack.model import Hoap2Model

pytestmark = pytest.mark.timeout(120)


@dataclass(frozen=True)
class Case:
    """One backend under test.

    Attributes:
        name: its registry name.
        fields: the config fields it is built with.
        track_tol: how close a held target is reached [rad] (a simulated servo sags).
        clock_tol: the resolution of the frame stamps [s] (the device clock counts us).
        home: the posture to put a persistent robot back in after a test [rad], or None
            when every backend starts a fresh robot.
    """

    name: str
    fields: dict[str, Any] = field(default_factory=dict)
    track_tol: float = 1e-9
    clock_tol: float = 1e-12
    home: np.ndarray | None = None


@pytest.fixture(scope="module")
def emulator(tmp_path_factory, model) -> Iterator[Case]:
    """The hoap2 case: an emulator on a pty for the module, and its start posture."""
    with EmulatorProcess(tmp_path_factory.mktemp("contract") / "hoap2") as emu:
        fields = {"port": str(emu.link), "deadline": 1.0, "device_deadline": 5.0,
                  "timeout": 0.01}
        with make_backend("hoap2", model, **fields) as probe:
            home = np.array(probe.read().q)
        yield Case("hoap2", fields, track_tol=1e-3, clock_tol=1e-9, home=home)


IN_PROCESS = {"mock": Case("mock"), "dart": Case("dart", track_tol=0.01)}


@pytest.fixture(params=[*IN_PROCESS, "hoap2"])
def case(request) -> Case:
    if request.param in IN_PROCESS:
        return IN_PROCESS[request.param]
    return request.getfixturevalue("emulator")


@pytest.fixture
def build(case, model) -> Iterator[Callable[..., Backend]]:
    """Build the case's backend (``build(max_step=0.002)``); all closed after the test, and a
    persistent robot put back home."""
    built: list[Backend] = []

    def make(config: BackendConfig | None = None, **more: Any) -> Backend:
        fields = more if config is not None else {**case.fields, **more}
        built.append(make_backend(case.name, model, config, **fields))
        return built[-1]

    try:
        yield make
    finally:
        for robot in built:
            robot.close()
        if case.home is not None:
            _return_home(case, model)


@pytest.fixture
def backend(build) -> Backend:
    return build()


def _return_home(case: Case, model: Hoap2Model, ticks: int = 600) -> None:
    """Drive a persistent robot back to ``case.home`` through a fresh session."""
    home = case.home
    with make_backend(case.name, model, **case.fields) as robot:
        robot.activate()
        for _ in range(ticks):
            robot.write(JointCommand(home))
            robot.step()
            if np.abs(robot.read().q - home).max() < 1e-6:
                return
    raise AssertionError(f"{case.name}: the robot did not return home in {ticks} ticks")


def _active(backend: Backend) -> Backend:
    backend.configure()
    backend.activate()
    return backend


# -- the registry and the config ------------------------------------------------------
def test_registry_lists_the_backend_and_refuses_unknown_names(case):
    """An unknown name is an UnknownBackend (a HalError and a KeyError) listing the valid ones."""
    assert case.name in names()
    with pytest.raises(UnknownBackend, match="unknown backend 'nope'; valid: mock, dart, hoap2"
                       ) as err:
        make_backend("nope")
    assert case.name in err.value.valid and case.name in str(err.value)
    assert isinstance(err.value, HalError) and isinstance(err.value, KeyError)


def test_unknown_config_field_is_refused_naming_it(case, build):
    """A config field the backend does not have is a HalError naming it and the valid ones."""
    config = backend_class(case.name).config_class(**case.fields)
    with pytest.raises(HalError, match="has no option 'nope'; its options: .*max_step"):
        build(config, nope=1)


def test_unknown_field_is_refused_naming_it_when_built_from_fields(case, build):
    """The same through fields alone (``make_backend("mock", nope=1)``)."""
    with pytest.raises(HalError, match="'nope'"):
        build(nope=1)


def test_backend_is_built_from_its_config_class(case, model, build):
    """The registry builds the class from its config_class instance and keeps that config
    (frozen); the config's max_step is the clamp's per-tick step; another class is refused."""
    cls = backend_class(case.name)
    config = cls.config_class(**case.fields)
    assert isinstance(config, BackendConfig)
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.max_step = 0.1  # type: ignore[misc]
    backend = build(dataclasses.replace(config, max_step=0.002))
    assert type(backend) is cls and type(backend.config) is cls.config_class
    assert backend.config == dataclasses.replace(config, max_step=0.002)
    q = _active(backend).read().q
    i = model.joint_index("r_elbow")
    applied = backend.write(JointCommand(q + 1.0 * (np.arange(len(q)) == i)))
    assert applied.q_target[i] == pytest.approx(q[i] + 0.002)
    with pytest.raises(HalError, match=f"takes a {cls.config_class.__name__}, got "
                                       "BackendConfig"):
        build(BackendConfig())  # a config of another class is refused, naming both


# -- the lifecycle ----------------------------------------------------------------------
def test_read_before_configure_raises(backend):
    """Reading an unconfigured backend is a lifecycle error naming the allowed states."""
    with pytest.raises(LifecycleError, match="cannot read in state UNCONFIGURED; allowed in: "
                                             "INACTIVE, ACTIVE, ERROR") as err:
        backend.read()
    assert err.value.operation == "read" and err.value.state is State.UNCONFIGURED


def test_write_before_activate_raises(backend):
    """A configured but inactive backend refuses commands."""
    backend.configure()
    assert backend.state is State.INACTIVE
    frame = backend.read()
    with pytest.raises(LifecycleError, match="cannot write in state INACTIVE"):
        backend.write(JointCommand(frame.q))


@pytest.mark.parametrize("operation, state", [
    ("activate", "UNCONFIGURED"), ("step", "UNCONFIGURED"), ("deactivate", "UNCONFIGURED"),
    ("reset", "UNCONFIGURED"),
])
def test_out_of_order_calls_raise_before_configure(backend, operation, state):
    """Each transition is allowed only from its states; the error says which."""
    with pytest.raises(LifecycleError, match=f"cannot {operation} in state {state}"):
        getattr(backend, operation)()
    assert backend.state is State.UNCONFIGURED


def test_out_of_order_calls_raise_once_configured(backend):
    """Configure twice, deactivate while inactive, activate while active: each refused."""
    backend.configure()
    with pytest.raises(LifecycleError, match="cannot configure in state INACTIVE"):
        backend.configure()
    with pytest.raises(LifecycleError, match="cannot deactivate in state INACTIVE"):
        backend.deactivate()
    backend.activate()
    with pytest.raises(LifecycleError, match="cannot activate in state ACTIVE; allowed in: "
                                             "INACTIVE"):
        backend.activate()
    with pytest.raises(LifecycleError, match="cannot reset in state ACTIVE"):
        backend.reset()
    assert backend.state is State.ACTIVE


def test_lifecycle_round_trip(backend):
    """configure -> activate -> deactivate -> activate -> close; close is idempotent."""
    with backend:
        assert backend.state is State.INACTIVE
        backend.step()  # stepping while inactive is allowed: the servos hold
        backend.activate()
        backend.step()
        backend.deactivate()
        assert backend.state is State.INACTIVE
        backend.activate()
        assert backend.state is State.ACTIVE
    assert backend.state is State.FINALIZED
    backend.close()
    with pytest.raises(LifecycleError, match="cannot read in state FINALIZED"):
        backend.read()


def test_context_manager_closes_on_an_exception(backend):
    """``with backend`` configures on entry and closes on exit, also when the body raises."""
    with pytest.raises(RuntimeError, match="the body failed"):
        with backend as robot:
            assert robot is backend and robot.state is State.INACTIVE
            robot.activate()
            raise RuntimeError("the body failed")
    assert backend.state is State.FINALIZED


def test_error_state_holds_and_refuses_commands_until_reset(backend, case):
    """fault() enters ERROR: the reason is kept, frames say FAULT, writes are refused, the
    robot holds its posture while stepped; reset -> UNCONFIGURED and configure works again."""
    _active(backend)
    q_before = np.array(backend.read().q)
    backend.fault("contract test")
    assert backend.state is State.ERROR and backend.error_reason == "contract test"
    backend.fault("a second reason")  # the first reason stays
    assert backend.error_reason == "contract test"
    with pytest.raises(LifecycleError, match="cannot write in state ERROR"):
        backend.write(backend.hold_command())
    for _ in range(20):
        backend.step()
    frame = backend.read()
    assert frame.health & Health.FAULT
    assert np.abs(frame.q - q_before).max() <= case.track_tol
    backend.reset()
    assert backend.state is State.UNCONFIGURED and backend.error_reason is None
    backend.configure()
    assert not backend.read().health & Health.FAULT


# -- frames ---------------------------------------------------------------------------
def test_frame_shapes_and_read_only(backend, model):
    """A frame has 21 joints, 8 sole forces, a 3-axis IMU, and its arrays cannot be written."""
    frame = _active(backend).read()
    assert frame.q.shape == frame.dq.shape == (len(model.joint_names),)
    assert frame.sole_forces.shape == (len(SOLE_FORCE_ORDER),)
    assert frame.gyro.shape == frame.accel.shape == (3,)
    assert isinstance(frame.health, Health) and np.isfinite(frame.t)
    for name in ("q", "dq", "sole_forces", "gyro", "accel"):
        with pytest.raises(ValueError):
            getattr(frame, name)[0] = 1.0
    assert backend.joint_names == model.joint_names


def test_ground_truth_shapes_and_read_only(backend):
    """A simulator's ground truth: base pose (7,), twist (6,), CoM (3,), all read-only."""
    frame = _active(backend).read()
    if frame.truth is None:
        pytest.skip("this backend reports no ground truth (a real robot does not know it)")
    truth = frame.truth
    assert truth.base_pose.shape == (7,) and truth.base_velocity.shape == (6,)
    assert truth.com.shape == truth.ball_position.shape == truth.ball_velocity.shape == (3,)
    assert np.linalg.norm(truth.base_pose[3:]) == pytest.approx(1.0)
    with pytest.raises(ValueError):
        truth.com[0] = 0.0
    assert {"l_foot", "r_foot"} <= truth.contacts


def test_time_stamps_advance_one_tick_per_step(backend, case):
    """Each step advances the frame stamp by exactly one 1 ms tick (simulated or device time)."""
    _active(backend)
    t0 = backend.read().t
    hold = backend.hold_command()
    for _ in range(7):
        backend.write(hold)
        backend.step()
    assert backend.read().t - t0 == pytest.approx(7e-3, abs=case.clock_tol)


# -- commands -------------------------------------------------------------------------
def test_bad_commands_are_refused_without_a_fault(backend, model):
    """Wrong length and NaN commands are the caller's error: a CommandError naming the field
    and the joint, nothing counted, the robot stays active and takes the next command."""
    q = _active(backend).read().q.copy()
    with pytest.raises(CommandError, match="q_target must have 21 values, got shape \\(20,\\)"):
        backend.write(JointCommand(np.zeros(20)))
    k = model.joint_index("l_knee")
    bad = q.copy()
    bad[k] = np.nan
    with pytest.raises(CommandError, match="q_target is not finite at joint 'l_knee'") as err:
        backend.write(JointCommand(bad))
    assert err.value.field == "q_target" and err.value.joint == "l_knee"
    dq = np.zeros_like(q)
    dq[model.joint_index("waist")] = np.inf
    with pytest.raises(CommandError, match="dq_ff is not finite at joint 'waist'"):
        backend.write(JointCommand(q, dq))
    assert backend.state is State.ACTIVE and backend.error_reason is None
    assert backend.clamp.counts.total == 0
    backend.write(backend.hold_command())
    backend.step()
    assert not backend.read().health & Health.FAULT


def test_write_returns_the_applied_command(backend, model):
    """Within the limits the applied command is the target itself, read-only; no clamp counted."""
    q = _active(backend).read().q
    target = q + 0.001
    applied = backend.write(JointCommand(target))
    np.testing.assert_array_equal(applied.q_target, target)
    assert applied.dq_ff is None and backend.clamp.counts.total == 0
    with pytest.raises(ValueError):
        applied.q_target[0] = 0.0


def test_clamps_act_and_are_counted(backend, model):
    """Step, position and velocity clamps limit the command and each one is counted."""
    _active(backend)
    q = backend.read().q.copy()
    i, j = model.joint_index("r_elbow"), model.joint_index("waist")
    target = q.copy()
    target[i] += 1.0  # far: the per-tick step clamp acts
    dq = np.zeros_like(q)
    dq[j] = 100.0  # beyond the velocity limit
    applied = backend.write(JointCommand(target, dq))
    assert applied.q_target[i] == pytest.approx(q[i] + 0.005)  # 5 rad/s x 1 ms
    assert applied.dq_ff[j] == pytest.approx(model.velocity_limit[j])
    counts = backend.clamp.counts
    assert counts.step[i] == 1 and counts.velocity[j] == 1 and counts.total == 2
    # keep pushing past the joint's upper limit: the position clamp takes over there
    for _ in range(400):
        applied = backend.write(JointCommand(target + 10.0 * (np.arange(len(q)) == i)))
        backend.step()
    assert applied.q_target[i] == pytest.approx(model.upper[i])
    assert counts.position[i] > 0
    assert backend.clamp.counts.as_dict(model.joint_names)["position"]["r_elbow"] > 0


def test_hold_command_holds_the_measured_then_the_applied_posture(backend):
    """Before any write hold_command is the posture measured on activate; after one, the last
    applied target. Writing it moves nothing and clamps nothing."""
    backend.configure()
    np.testing.assert_array_equal(backend.hold_command().q_target, backend.read().q)
    backend.activate()
    q = backend.read().q
    np.testing.assert_array_equal(backend.hold_command().q_target, q)
    applied = backend.write(JointCommand(q + 0.003))
    hold = backend.hold_command()
    np.testing.assert_array_equal(hold.q_target, applied.q_target)
    assert not np.shares_memory(hold.q_target, applied.q_target)  # the caller's own copy
    np.testing.assert_array_equal(backend.write(hold).q_target, applied.q_target)
    assert backend.clamp.counts.total == 0


def test_estop_from_another_thread_holds_the_joints_until_the_next_activate(backend, case):
    """estop() from another thread while the loop writes a moving target: from the tick it
    engaged on, every applied target is the last one applied before it, whatever is written,
    and the joints come to rest; a second estop does nothing; after deactivate (and the
    device's stop released, where there is one) activate clears it."""
    _active(backend)
    q0 = np.array(backend.read().q)
    engaged: list[bool] = []
    other = threading.Thread(target=lambda: engaged.append(backend.estop("contract")))
    applied: list[tuple[int, np.ndarray]] = []
    for k in range(80):
        if k == 20:
            other.start()
        backend.read()
        tick = backend.ticks
        applied.append((tick, backend.write(JointCommand(q0 + 0.0004 * k)).q_target))
        backend.step()
    other.join(5.0)
    assert engaged == [True] and backend.estopped == "contract"
    assert backend.estop("again") is False and backend.state is State.ACTIVE
    k0 = backend.estop_tick
    assert k0 is not None and 20 <= k0 < 80
    before = [q for tick, q in applied if tick < k0]
    held = [q for tick, q in applied if tick >= k0]
    assert held and all(np.array_equal(q, before[-1]) for q in held)
    q_then = np.array(backend.read().q)
    for _ in range(20):
        backend.write(JointCommand(q0 - 0.01))
        backend.step()
    assert np.abs(backend.read().q - q_then).max() <= max(case.track_tol, 1e-3)
    backend.deactivate()
    release = getattr(backend, "release_estop", None)
    if release is not None:
        release()
    backend.activate()
    assert backend.estopped is None and backend.estop_tick is None


@pytest.mark.parametrize("joint", ["l_shoulder_roll", "r_hip_yaw", "waist"])
def test_commanded_joint_moves_in_model_order(backend, model, case, joint):
    """Commanding one joint (by model index) moves that joint in the frame and not the others
    (through the wire order and the signs on the serial robot)."""
    _active(backend)
    q0 = backend.read().q.copy()
    i = model.joint_index(joint)
    step = 0.2 if q0[i] + 0.2 <= model.upper[i] else -0.2
    target = q0.copy()
    for k in range(60):  # a ramp of 0.004 rad per tick, below the per-tick clamp
        target[i] = q0[i] + step * min(1.0, (k + 1) * 0.004 / 0.2)
        backend.write(JointCommand(target))
        backend.step()
    for _ in range(200):
        backend.write(JointCommand(target))
        backend.step()
    q = backend.read().q
    assert q[i] - q0[i] == pytest.approx(step, abs=case.track_tol)
    assert np.delete(np.abs(q - q0), i).max() < case.track_tol
