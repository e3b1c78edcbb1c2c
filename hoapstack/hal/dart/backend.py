"""The DART-simulated HOAP-2 behind the backend contract.

Example::

    from hoapstack.hal.dart.backend import DartBackend
    with DartBackend() as robot:         # configure: world built, crouched, feet flat
        robot.activate()
        for _ in range(1000):            # 1 s of simulated time, lock-stepped
            frame = robot.read()
            robot.write(robot.hold_command())
            robot.step()

``configure()`` builds one :class:`~hoapstack.hal.dart.simulation.Simulation`
(the world, the servos, the sensors and the per-tick state, settled at rest
for t = 0); ``close()`` drops it, and DART frees the world with it.

Stepping: lock-step by default (``step()`` advances one tick at once); with
``realtime=True`` each ``step()`` also waits for the wall clock
(:mod:`.pacing`; ticks that finish after their deadline set
:attr:`Health.LATE`). Deterministic: DART runs single-threaded with no
randomness, so the same configuration and commands give a bit-identical
trajectory (:meth:`DartBackend.state_hash`).

Divergence: after every tick the state is checked (:mod:`.state.divergence`:
finite, joint speeds below ``max_joint_speed``, torso and ball speeds below
``max_body_speed``); a violation raises
:class:`~hoapstack.hal.exceptions.SimulationDiverged` naming the joint or
body, and the backend enters ERROR and stops integrating. A native crash has
not been seen; callers that must survive one anyway (e.g. a CMA-ES sweep over
wild parameters) should run episodes in ``multiprocessing`` workers, as
hoapstack.learning's parallel rollouts do.

Plant errors (``plant_error``, :mod:`hoapstack.hal.plant_errors`): the links, servo gains and
joint friction are built into the world; the sensor errors rewrite each frame's q and sole
forces, the sensor noise (drawn once per tick, seeded: :mod:`hoapstack.hal.sensor_noise`)
q, the sole forces, gyro and accelerometer (the ground truth stays true), encoder offsets
shift the angle each servo holds, and a latency of L ticks applies each command L ticks
after it was written.
"""

from __future__ import annotations

from collections import deque
from typing import TYPE_CHECKING, Any

import numpy as np

from hoapstack.calibration import load_calibration
from hoapstack.constants import TICK
from hoapstack.hal.backend import Backend
from hoapstack.hal.capabilities import (
    HasBall,
    LockStepped,
    Paced,
    Pushable,
    ServoStatistics,
    StartPosture,
)
from hoapstack.hal.dart.pacing import WallClockPacer
from hoapstack.hal.dart.targets import BallConfig
from hoapstack.hal.dart.world import DartConfig
from hoapstack.hal.exceptions import HalError
from hoapstack.hal.plant_errors import resolve_plant
from hoapstack.hal.sensor_noise import SensorNoise
from hoapstack.hal.types import GroundTruth, Health, JointCommand, SensorFrame
from hoapstack.model import Hoap2Model

if TYPE_CHECKING:  # the world and its compiled kernels load at configure (_on_configure),
    # not when a command line's parser reads DartConfig's options
    from hoapstack.hal.dart.servo_law import ServoLaw
    from hoapstack.hal.dart.simulation import Simulation

REALTIME_SLACK = 0.02  # [s] behind schedule before real-time pacing restarts from now

__all__ = ["DartBackend", "DartConfig"]


class DartBackend(Backend, StartPosture, Pushable, HasBall, ServoStatistics, Paced,
                  LockStepped):
    """The simulated HOAP-2 (see the module docstring).

    Args:
        model: the nominal model (joint order, sensor frames, limits); loaded when None.
        config: the simulation; ``DartConfig()`` when None.
        **fields: DartConfig fields overriding ``config`` (e.g. ``realtime=True``).
    """

    name = "dart"
    config_class = DartConfig
    config: DartConfig

    def __init__(self, model: Hoap2Model | None = None, config: DartConfig | None = None,
                 **fields: Any):
        super().__init__(model, config, **fields)
        self._sim: Simulation | None = None  # made by configure, dropped by close
        self._servo: ServoLaw | None = None  # the last world's servos: counts outlive close
        self._pacer = WallClockPacer(TICK, REALTIME_SLACK)
        self.plant = resolve_plant(self.config.plant_error)
        self._in_flight: deque[tuple[int, JointCommand]] = deque()  # (due tick, command)
        self._noise: SensorNoise | None = None  # made by configure: the stream restarts

    @property
    def simulation(self) -> Simulation:
        """The DART world and its parts (tests, benchmarks); exists from configure to close."""
        if self._sim is None:
            raise HalError(f"the {self.name!r} backend has no world: configure it first")
        return self._sim

    # -- the lifecycle -----------------------------------------------------------
    def _on_configure(self) -> None:
        from hoapstack.hal.dart.simulation import Simulation  # the world: only now

        self._pacer = WallClockPacer(TICK, REALTIME_SLACK)  # late ticks count from here
        self._sim = Simulation(self.model, self.config, self._start_posture())
        self._servo = self._sim.servo
        self._in_flight.clear()
        self._noise = SensorNoise(self.plant) if self.plant.noisy else None
        if self._noise is not None:
            self._noise.draw()  # the noise of the t = 0 frame

    def _start_posture(self) -> np.ndarray:
        if self.config.initial_q is not None:
            q = np.asarray(self.config.initial_q, dtype=float)
            if q.shape != (len(self.model.joint_names),):
                raise HalError(f"initial_q must have {len(self.model.joint_names)} values, "
                               f"got {q.shape}")
            return q
        calibration = load_calibration(self.model.joint_names, self.config.calibration)
        return calibration.posture(self.config.posture)

    def _on_activate(self) -> None:
        self._pacer.restart()

    def _on_close(self) -> None:
        """Drop the world (DART frees it with the last reference)."""
        self._sim = None

    def _on_error(self, reason: str) -> None:
        """Hold: the servos keep the last target (a diverged world stops integrating)."""
        if self._sim is not None:  # a fault while configuring has no world yet
            self._sim.hold()

    def _on_estop(self, hold: JointCommand) -> None:
        """The held targets at once: commands still in flight (a latency plant error) are
        dropped, not applied after the stop."""
        self._in_flight.clear()
        self._actuate(hold)

    # -- the contract ------------------------------------------------------------
    def _write(self, command: JointCommand) -> None:
        if self.plant.latency_ticks:
            # written before step k, in effect from step k + latency_ticks
            self._in_flight.append((self.ticks + self.plant.latency_ticks, command))
        else:
            self._actuate(command)

    def _actuate(self, command: JointCommand) -> None:
        q = command.q_target
        if self.plant.encoders_off:
            q = self.plant.actuated(q)  # the servo's own encoder is off
        self.simulation.set_target(q, command.dq_ff)

    def _step(self) -> None:
        sim = self.simulation
        if sim.diverged:  # a diverged world no longer integrates, nor waits for the clock
            return
        while self._in_flight and self._in_flight[0][0] <= self.ticks:
            self._actuate(self._in_flight.popleft()[1])
        sim.advance((self.ticks + 1) * TICK)
        if self._noise is not None:
            self._noise.draw()  # once per tick, however often the frame is read

    def _pace(self) -> None:
        """Real time: wait for the wall clock of the tick just stepped (none for a diverged
        world, which no longer integrates)."""
        if self.config.realtime and self._sim is not None and not self._sim.diverged:
            self._pacer.wait(self.ticks)

    def _read(self) -> SensorFrame:
        sim = self.simulation
        health = Health.FAULT if sim.diverged or self.error_reason else Health.OK
        if self._pacer.late:
            health |= Health.LATE
        r = sim.readings
        q, forces, gyro, accel = sim.state.q, r.sole_forces, r.gyro, r.accel
        if self.plant.senses_wrong:
            q, forces = self.plant.measured(q, forces)
        if self._noise is not None:
            q, forces, gyro, accel = self._noise.apply(q, forces, gyro, accel)
        return SensorFrame(self.ticks * TICK, q, sim.state.dq, forces, gyro, accel,
                           health, sim.truth())

    def truth(self) -> GroundTruth:
        """Simulator ground truth (base pose and twist, CoM, ball, contacts).

        ``contacts`` names: "l_foot" / "r_foot" (the sole touches the floor),
        "ball" (the fist touched the punch target during the last tick: the ball, or the
        car with ``target="car"``), "ball_stand" / "ball_floor" (the ball rests on its
        stand / the floor). ``ball_position`` and ``ball_velocity`` are the target's (the
        car's: its bumper's centre); without one they are NaN.
        """
        return self.simulation.truth()

    # -- simulation extras ---------------------------------------------------------
    @property
    def sim_time(self) -> float:
        """Simulated time since configure [s]."""
        return self.ticks * TICK

    @property
    def q_start(self) -> np.ndarray:
        """The posture the robot was built and settled in (21,) [rad], read-only."""
        return self.simulation.q_start

    @property
    def servo(self) -> ServoLaw:
        """The servo law of the last configured world (``servo.saturated`` counts the
        physics steps at the torque limit per joint since t = 0; kept after close)."""
        if self._servo is None:
            raise HalError(f"the {self.name!r} backend has no servos: configure it first")
        return self._servo

    @property
    def late_ticks(self) -> int:
        """Real-time ticks since configure that ended after their deadline."""
        return self._pacer.late_ticks

    def set_ball_state(self, position, velocity=(0.0, 0.0, 0.0)) -> None:
        """Place the target (tests and task resets) [m], [m/s]; the car only along its
        table."""
        self.simulation.set_ball_state(position, velocity)

    def push(self, force, duration: float, body: str = "torso") -> None:
        """Apply a constant world-frame force [N] at a body's origin for ``duration`` [s]
        from the next tick on (impulse = force * duration; tests and ``sim --push``)."""
        self.simulation.push(force, duration, body)

    # -- capabilities (hoapstack.hal.capabilities) ------------------------------------
    def start_posture(self) -> np.ndarray:
        """The posture the robot was built in [rad], (21,): the servos settled under it."""
        return self.q_start

    @classmethod
    def ball_fields(cls, position, radius: float) -> dict:
        """The config fields that place a ball of ``radius`` [m] at ``position`` [m] (or,
        with ``target="car"``, the car's bumper of that radius there)."""
        x, y, z = (float(v) for v in position)
        return {"ball": BallConfig(position=(x, y, z), radius=radius)}

    def ball_mass(self) -> float:
        """The target's mass [kg]: the ball's, or the car's."""
        if self.config.target == "car":
            return float(self.config.car.mass)
        return float(self.config.ball.mass)

    def torque_saturations(self) -> int:
        """Physics steps x joints whose servo torque hit its limit since t = 0."""
        return int(self._servo.saturated.sum()) if self._servo is not None else 0

    def late_tick_count(self) -> int:
        """Real-time ticks that ended after their deadline."""
        return int(self.late_ticks)

    def lock_stepped(self) -> bool:
        """Unless ``realtime``: the world waits for ``step()``."""
        return not self.config.realtime

    def sole_corner_positions(self) -> np.ndarray:
        """World positions (8, 3) of the eight sole sensors (ground truth)."""
        return self.simulation.soles.corner_positions()

    def state_hash(self) -> str:
        """SHA-256 over the full simulated state and the servo targets (hex)."""
        return self.simulation.state_hash(self.ticks)
