"""A kinematic HOAP-2 for fast tests of everything above the HAL.

Example::

    from hoapstack.hal.mock import MockBackend, MockConfig, MockFaults
    robot = MockBackend(config=MockConfig(lag=0.01, faults=MockFaults(drop_rate=0.1, seed=1)))
    robot = MockBackend(lag=0.01)                     # one field over the defaults

Commands become state, optionally through a first-order lag of time constant
tau (exact discretisation over one tick dt):

.. math::

    q_{k+1} = q_k + (1 - e^{-dt/\\tau}) (q^{cmd}_k - q_k), \\qquad
    \\dot q_{k+1} = (q_{k+1} - q_k) / dt

The feet stay flat on z = 0 (the torso is placed by ``Hoap2Model.standing_base``
each tick) and the sole forces are static: the weight m g is split between the
feet in proportion to where the CoM projection lies between them, and within
each foot by bilinear corner weights at the CoM's x, so the ZMP computed from
the eight forces is the CoM's ground projection (clipped to the support area).
The IMU reads gravity in the torso frame, no rotation rate. Ground truth
carries the base pose and the model CoM; the mock has no ball (its position
is NaN) and both feet always touch.

Fault injection (:class:`MockFaults`, seeded): dropped reports (the frame
repeats the previous state, flagged DROPPED), stale reports (same data,
STALE), late reports (the frame's stamp lags one tick, LATE), and a hard fault
at a given tick that sends the backend to ERROR.

What ``configure`` creates (the joint state, the applied target, the last frame,
the fault draws' generator) lives in one :class:`MockState`, made fresh on each
configure, so a reset and configure start the robot again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from hoapstack.calibration import load_calibration
from hoapstack.constants import GRAVITY, TICK
from hoapstack.hal.backend import Backend
from hoapstack.hal.capabilities import LockStepped, StartPosture
from hoapstack.hal.config import BackendConfig
from hoapstack.hal.exceptions import HalError
from hoapstack.hal.lifecycle import State
from hoapstack.hal.types import GroundTruth, Health, JointCommand, SensorFrame
from hoapstack.model import Hoap2Model


class InjectedFault(HalError):
    """The mock's scheduled hard fault."""


@dataclass(frozen=True, slots=True)
class MockFaults:
    """What goes wrong, and when.

    Attributes:
        drop_rate, stale_rate, late_rate: per-read probabilities in [0, 1].
        fault_at_tick: raise :class:`InjectedFault` on this step (None: never).
        seed: random seed of the per-read draws.
    """

    drop_rate: float = 0.0
    stale_rate: float = 0.0
    late_rate: float = 0.0
    fault_at_tick: int | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("drop_rate", "stale_rate", "late_rate"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise HalError(f"{name} must be in [0, 1], got {value}")


@dataclass(frozen=True, slots=True)
class MockConfig(BackendConfig):
    """The mock's settings.

    Attributes:
        lag: first-order time constant tau [s]; 0 follows the command exactly.
        faults: what to inject.
        posture: calibration posture to start in.
        initial_q: start angles [rad] overriding ``posture``.
    """

    lag: float = 0.0
    faults: MockFaults = field(default_factory=MockFaults)
    posture: str = "crouched"
    initial_q: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if not (self.lag >= 0 and math.isfinite(self.lag)):
            raise HalError(f"lag must be >= 0, got {self.lag}")


@dataclass(slots=True)
class MockState:
    """What the mock's robot is doing, made fresh on each configure.

    Attributes:
        q, dq: joint angles [rad] and velocities [rad/s], (21,).
        q_cmd: the last applied target [rad], (21,).
        q_start: the posture it was configured in [rad], (21,), read-only.
        last: the last frame read (a dropped or stale report repeats it), or None.
        rng: the generator of the per-read fault draws (seeded by ``MockFaults.seed``).
    """

    q: np.ndarray
    dq: np.ndarray
    q_cmd: np.ndarray
    q_start: np.ndarray
    rng: np.random.Generator
    last: SensorFrame | None = None

    @classmethod
    def at_rest(cls, q: np.ndarray, seed: int) -> MockState:
        """Standing still at ``q`` [rad], commanded to stay there."""
        q = np.array(q, dtype=float)
        start = q.copy()
        start.setflags(write=False)
        return cls(q, np.zeros_like(q), q.copy(), start, np.random.default_rng(seed))


class MockBackend(Backend, StartPosture, LockStepped):
    """Commands become state (see the module docstring).

    Args:
        model: the nominal model; loaded when None.
        config: a :class:`MockConfig`; its defaults when None.
        **fields: MockConfig fields overriding ``config`` (e.g. ``lag=0.01``).

    Attributes:
        sim: the robot's :class:`MockState`, None until configured.
        injected: how many reports were dropped, stale or late, over the backend's life.
    """

    name = "mock"
    config_class = MockConfig
    config: MockConfig

    def __init__(self, model: Hoap2Model | None = None, config: MockConfig | None = None,
                 **fields: Any):
        super().__init__(model, config, **fields)
        lag = self.config.lag
        self.alpha = 1.0 if lag == 0 else 1.0 - math.exp(-TICK / lag)
        self.faults = self.config.faults
        self.injected = {"dropped": 0, "stale": 0, "late": 0}
        self.sim: MockState | None = None

    @property
    def q_start(self) -> np.ndarray | None:
        """The posture the robot was configured in [rad], (21,); None before configure."""
        return None if self.sim is None else self.sim.q_start

    def _on_configure(self) -> None:
        if self.config.initial_q is not None:
            q = np.array(self.config.initial_q, dtype=float)
        else:
            q = load_calibration(self.model.joint_names).posture(self.config.posture)
        self.sim = MockState.at_rest(q, self.faults.seed)

    def _live(self) -> MockState:
        """The robot's state; the lifecycle only calls the hooks below once configured."""
        if self.sim is None:
            raise HalError("the mock backend is not configured")
        return self.sim

    def start_posture(self) -> np.ndarray:
        """The posture the mock was configured in [rad], (21,)."""
        return self._live().q_start

    def lock_stepped(self) -> bool:
        """Always: the kinematic robot moves only in ``step()``."""
        return True

    def _write(self, command: JointCommand) -> None:
        self._live().q_cmd = np.array(command.q_target, dtype=float)

    def _step(self) -> None:
        f, s = self.faults, self._live()
        if f.fault_at_tick is not None and self.ticks + 1 >= f.fault_at_tick:
            raise InjectedFault(f"injected fault at tick {self.ticks + 1}")
        if self.state is not State.ACTIVE:
            return  # servos hold: a kinematic robot keeps its posture
        q_new = s.q + self.alpha * (s.q_cmd - s.q)
        s.dq = (q_new - s.q) / TICK
        s.q = q_new

    def _read(self) -> SensorFrame:
        f, s = self.faults, self._live()
        last = s.last
        if last is not None and self.state is not State.ERROR:
            draw = s.rng.random(3)
            if draw[0] < f.drop_rate:
                self.injected["dropped"] += 1
                return _flagged(last, Health.DROPPED, last.t)
            if draw[1] < f.stale_rate:
                self.injected["stale"] += 1
                return _flagged(last, Health.STALE, last.t)
            if draw[2] < f.late_rate:
                self.injected["late"] += 1
                fresh = self._fresh(s)
                s.last = _flagged(fresh, Health.LATE, fresh.t - TICK)
                return s.last
        s.last = self._fresh(s)
        return s.last

    def _fresh(self, s: MockState) -> SensorFrame:
        """The frame of the current state (see the module docstring)."""
        q, model = s.q, self.model
        base = model.standing_base(q)
        com = model.com(q, base)
        forces = static_sole_forces(model, q, base, com)
        R = base.rotation
        accel = R.T @ np.array([0.0, 0.0, GRAVITY])  # torso frame = IMU axes (the URDF's)
        pose = np.concatenate([base.translation, pin.Quaternion(R).coeffs()])
        truth = GroundTruth(pose, np.zeros(6), com, np.full(3, np.nan), np.zeros(3),
                            frozenset({"l_foot", "r_foot"}))
        health = Health.FAULT if self.error_reason else Health.OK
        return SensorFrame(self.ticks * TICK, q, s.dq, forces, np.zeros(3), accel, health, truth)


def _flagged(frame: SensorFrame, flag: Health, t: float) -> SensorFrame:
    """The frame's data, stamped t, its health the one flag (plus FAULT if it had it)."""
    return SensorFrame(t, frame.q, frame.dq, frame.sole_forces, frame.gyro, frame.accel,
                       (frame.health & Health.FAULT) | flag, frame.truth)


def static_sole_forces(model: Hoap2Model, q: np.ndarray, base: pin.SE3,
                       com: np.ndarray) -> np.ndarray:
    """Eight corner forces [N] whose ZMP is the CoM's ground projection (see module docstring)."""
    corners = model.sole_corners(q, base)  # (8, 3): l fl, fr, rl, rr, then r
    left, right = corners[:4], corners[4:]
    yl, yr = left[:, 1].mean(), right[:, 1].mean()
    share = min(max((com[1] - yr) / (yl - yr), 0.0), 1.0)
    weight = model.total_mass * GRAVITY
    out = np.empty(8)
    for k, (foot, F) in enumerate(((left, share * weight), (right, (1 - share) * weight))):
        x_front, x_rear = foot[0, 0], foot[2, 0]
        u = min(max((com[0] - x_rear) / (x_front - x_rear), 0.0), 1.0)
        v = 0.5  # the foot's share sits on its centre line: y is carried by the split
        out[4 * k:4 * k + 4] = F * np.array([u * v, u * (1 - v), (1 - u) * v, (1 - u) * (1 - v)])
    return out
