"""The toy car target: at rest it stays, rolling it obeys c_rr, the whole-body punch drives it
(DART, lock-stepped, simulated time)."""

from __future__ import annotations

import numpy as np
import pytest

from hoapstack.constants import GRAVITY, PHYSICS_DT, TICK
from hoapstack.hal.dart.backend import DartBackend
from hoapstack.hal.dart.targets import CarConfig
from hoapstack.hal.exceptions import HalError


@pytest.fixture(scope="module")
def car_backend(model):
    b = DartBackend(model, target="car")
    b.configure()
    b.activate()
    yield b
    b.close()


def _run(b, ticks: int) -> tuple[np.ndarray, np.ndarray]:
    """Hold the robot for ``ticks`` ticks; the car's x and x-speed after each."""
    hold, xs, vs = b.hold_command(), [], []
    for _ in range(ticks):
        b.write(hold)
        b.step()
        truth = b.read().truth
        xs.append(truth.ball_position[0])
        vs.append(truth.ball_velocity[0])
    return np.array(xs), np.array(vs)


def test_the_car_stands_where_the_ball_would_and_is_light(car_backend):
    frame = car_backend.read()
    np.testing.assert_array_equal(frame.truth.ball_position, car_backend.config.ball.position)
    assert car_backend.ball_mass() == CarConfig().mass == 0.05


def test_a_car_at_rest_stays_at_rest(car_backend):
    """500 ticks of the robot holding (its sway shakes nothing): the car does not creep."""
    b = car_backend
    p0 = b.config.ball.position
    b.set_ball_state(p0)
    xs, vs = _run(b, 500)
    assert np.abs(xs - p0[0]).max() == 0.0 and np.abs(vs).max() == 0.0


def test_a_pushed_car_decelerates_at_c_rr_g_and_stops_where_the_law_says(car_backend):
    """Pushed to v0 = 0.5 m/s: the speed falls at c_rr g (0.1 %), it stops after
    v0^2 / (2 c_rr g) = 0.4247 m and v0 / (c_rr g) = 1.70 s.

    Tolerances: DART's semi-implicit Euler moves the car by v_{n+1} dt, i.e. v0 dt / 2
    (50 um) short of the exact distance; the tanh smoothing adds 3 um of creep
    (hoapstack/hal/dart/targets/car.py); 0.1 mm covers both. Stop time: within 2 ticks.
    """
    b, cfg, v0 = car_backend, CarConfig(), 0.5
    p0 = np.array(b.config.ball.position)
    b.set_ball_state(p0, (v0, 0.0, 0.0))
    xs, vs = _run(b, 2000)
    rolling = (vs > 0.05) & (vs < 0.45)
    t = np.arange(1, len(vs) + 1) * TICK
    slope = np.polyfit(t[rolling], vs[rolling], 1)[0]
    assert -slope == pytest.approx(cfg.rolling_resistance * GRAVITY, rel=1e-3)
    stop = cfg.stopping_distance(v0)
    assert stop == pytest.approx(0.4247, abs=1e-4)
    assert xs[-1] - p0[0] == pytest.approx(stop, abs=1e-4)
    assert abs((xs[-1] - p0[0]) - stop) > 0.1 * v0 * PHYSICS_DT  # the integrator's, not zero
    t_stop = t[np.argmax(vs < cfg.creep_speed)]
    assert t_stop == pytest.approx(v0 / cfg.deceleration(), abs=2 * TICK)
    assert vs[-1] == pytest.approx(0.0, abs=1e-12)  # at rest, and stays


def test_the_car_only_rolls_along_its_table(car_backend):
    b = car_backend
    x, y, z = b.config.ball.position
    with pytest.raises(HalError, match="rolls along x"):
        b.set_ball_state((x, y + 0.01, z))
    with pytest.raises(HalError, match="rolls along x"):
        b.set_ball_state((x, y, z), (0.1, 0.1, 0.0))
    with pytest.raises(HalError, match="target must be one of ball, car"):
        DartBackend(target="boat")
    with pytest.raises(ValueError, match="rolling_resistance"):
        CarConfig(rolling_resistance=-0.1)


def test_a_whole_body_punch_drives_the_car(model):
    """The learning task's punch with the CoM held still (the initial policy) on DART with
    the car: the fist drives it off at a speed a fist can give (at most twice the fist's,
    an elastic blow from an infinitely heavy fist), along x only; the robot stays up."""
    from hoapstack.learning.task import PunchEnv

    env = PunchEnv(backend_options={"target": "car"})
    env.reset(seed=0)
    assert env.ball_mass == 0.05
    done, info, speeds = False, {}, []
    while not done:
        _, _, terminated, truncated, info = env.step(np.zeros(1))
        speeds.append(np.asarray(env.backend.read().truth.ball_velocity))
        done = terminated or truncated
    v = np.array(speeds)
    assert not info["fell"], info
    peak = float(v[:, 0].max())
    fist_speed = env.punch.p * 2 * np.pi * env.punch.frequency  # the stroke's peak, 0.42 m/s
    assert 0.1 < peak < 2.0 * fist_speed, (peak, fist_speed)
    assert np.abs(v[:, 1:]).max() == 0.0  # the wheels take the sideways and vertical blow
    assert info["momentum"] == pytest.approx(0.05 * peak, rel=0.02)
    env.close()
