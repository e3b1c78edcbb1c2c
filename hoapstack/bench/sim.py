"""How fast the DART HOAP-2 runs, and where the time goes (``hoapstack bench sim``).

Example::

    from hoapstack.bench.sim import format_report, measure
    print(format_report(measure(seconds=3.0)))

The robot holds the crouched stance (the ball on its stand) and is timed in
three ways, each over ``seconds`` of simulated time:

1. physics alone: ``Simulation.physics_tick`` (five 0.2 ms steps of the servo
   law and DART's ``world.step()``, plus the constraint-force and fist-contact
   bookkeeping), and a copy of its loop that times servo and DART apart;
2. the sensors: the per-tick state fetch, divergence check and sensor sampling;
3. the HAL in the loop: ``read() -> write(hold) -> step()`` through the
   public contract, timed per call;
4. the HAL and the whole-body controller in the loop (quiet stance):
   ``read() -> Controller.tick -> write -> step()``
   (``real_time_factor_with_controller``).

real-time factor = simulated time / time spent. Time is the thread's CPU
time (``time.thread_time``): what one core spends on the loop, even when
other processes share the machine (the wall-clock figure of the same run is
``wall_real_time_factor``). Each timing is cut into ten chunks and the
fastest chunk counts, because other processes also evict caches and steal
whole chunks; the load is printed as ``load_average``.

Reading the breakdown: DART updates body transforms lazily, so the first
getter after ``world.step()`` that needs a body's world pose (the sole
sensors' Jacobians, the fist-ball gap, the CoM in the ground truth) pays
for that part of the forward kinematics, which ``world.step()`` alone would
pay inside the next step. The parts therefore overlap a little and ``other``
(the HAL loop minus the parts timed alone) also holds the cache misses of
the interleaved loop; ``python_us_per_tick`` is the whole tick minus the
DART steps timed alone.
"""

from __future__ import annotations

import os
import time

import numpy as np

from hoapstack.bench import Progress
from hoapstack.constants import TICK
from hoapstack.hal.types import JointCommand

CLOCK = time.thread_time  # CPU time of this thread: what one core spends, whatever else runs


def _physics(backend, ticks: int) -> dict[str, float]:
    """Servo law and world.step timed separately (mirrors Simulation.physics_tick)."""
    sim = backend.simulation
    robot, world, servo = sim.robot, sim.world, sim.servo
    servo.set_target(np.array(backend.q_start), None)
    t_servo = t_dart = 0.0
    pc = CLOCK
    start = pc()
    for _ in range(ticks):
        for _ in range(backend.config.substeps):
            a = pc()
            robot.setForces(servo.torques(robot.getPositions(), robot.getVelocities()))
            b = pc()
            world.step()
            t_dart += pc() - b
            t_servo += b - a
    wall = pc() - start
    steps = ticks * backend.config.substeps
    return {"wall": wall, "dart_step_us": t_dart / steps * 1e6,
            "servo_law_us": t_servo / steps * 1e6}


def _physics_tick(backend, ticks: int) -> dict[str, float]:
    """The backend's own physics tick (servo, DART, constraint-force and fist bookkeeping)."""
    pc = CLOCK
    start = pc()
    sim = backend.simulation
    for _ in range(ticks):
        sim.physics_tick()
    wall = pc() - start
    return {"wall": wall, "tick_us": wall / ticks * 1e6}


def _sensors(backend, ticks: int) -> dict[str, float]:
    """Per-tick state fetch, divergence check and sensor sampling [us]."""
    pc = CLOCK
    start = pc()
    sim = backend.simulation
    for k in range(ticks):
        sim.fetch()
        sim.check(k * TICK)
        sim.sense()
    wall = pc() - start
    return {"wall": wall, "sensors_us": wall / ticks * 1e6}


def _sensor_parts(backend, ticks: int) -> dict[str, float]:
    """The sensors' three parts apart [us]: state fetch + checks, sole sensors, the rest."""
    pc = CLOCK
    t_check = t_soles = 0.0
    start = pc()
    sim = backend.simulation
    for k in range(ticks):
        a = pc()
        sim.fetch()
        sim.check(k * TICK)
        b = pc()
        sim.soles.update(sim.tau_c)
        t_soles += pc() - b
        t_check += b - a
    wall = pc() - start
    return {"wall": wall, "fetch_and_checks_us": t_check / ticks * 1e6,
            "sole_sensors_us": t_soles / ticks * 1e6}


def _best(timing, backend, ticks: int, chunks: int) -> dict[str, float]:
    """The fastest of ``chunks`` runs of ``ticks / chunks`` ticks each, scaled to ``ticks``:
    on a shared machine the least-disturbed chunk is the figure that repeats."""
    per = max(1, ticks // chunks)
    best = min((timing(backend, per) for _ in range(chunks)), key=lambda r: r["wall"])
    return {**best, "wall": best["wall"] * ticks / per}


def _hal_loop(backend, ticks: int) -> dict[str, float]:
    """read -> write -> step through the public contract, per call [us]."""
    hold = JointCommand(np.array(backend.q_start))
    t_read = t_write = t_step = 0.0
    pc = CLOCK
    wall_start = time.perf_counter()
    start = pc()
    for _ in range(ticks):
        a = pc()
        backend.read()
        b = pc()
        backend.write(hold)
        c = pc()
        backend.step()
        d = pc()
        t_read += b - a
        t_write += c - b
        t_step += d - c
    wall = pc() - start
    return {"wall": wall, "read_us": t_read / ticks * 1e6, "write_us": t_write / ticks * 1e6,
            "step_us": t_step / ticks * 1e6, "clock_wall": time.perf_counter() - wall_start}


class _ControllerLoop:
    """read -> Controller.tick -> write -> step, one controller across the chunks."""

    def __init__(self, backend):
        from hoapstack.wholebody.controller import Controller

        self.controller = Controller(backend.model)

    def __call__(self, backend, ticks: int) -> dict[str, float]:
        tick, pc = self.controller.tick, CLOCK
        start = pc()
        for _ in range(ticks):
            backend.write(tick(backend.read()))
            backend.step()
        return {"wall": pc() - start}


def measure(seconds: float = 2.0, progress: Progress | None = None, chunks: int = 10,
            fields: dict | None = None) -> dict:
    """Run the four timings (see the module docstring); returns the figures.

    Each timing is split into ``chunks`` parts and the fastest part counts; ``fields``
    are DartConfig fields (e.g. ``physics_dt``, ``servo_model``).
    """
    from hoapstack.hal.dart.backend import DartBackend

    ticks = max(1, int(round(seconds / TICK)))
    backend = DartBackend(**(fields or {}))
    backend.configure()
    backend.activate()
    _hal_loop(backend, min(200, ticks))  # warm up caches and the allocator
    phys = _best(_physics, backend, ticks, chunks)
    physics_tick_us = _best(_physics_tick, backend, ticks, chunks)["tick_us"]
    if progress:
        progress.update(1)
    sensors_us = _best(_sensors, backend, ticks, chunks)["sensors_us"]
    parts = _best(_sensor_parts, backend, ticks, chunks)
    if progress:
        progress.update(1)
    hal = _best(_hal_loop, backend, ticks, chunks)
    if progress:
        progress.update(1)
    with_controller = _best(_ControllerLoop(backend), backend, ticks, chunks)
    if progress:
        progress.update(1)
    backend.close()
    substeps = backend.config.substeps
    sim = ticks * TICK
    dart_tick = phys["dart_step_us"] * substeps
    servo_tick = phys["servo_law_us"] * substeps
    tick_us = hal["wall"] / ticks * 1e6
    breakdown = {
        "dart_step": dart_tick,
        "servo_law": servo_tick,
        "physics_bookkeeping": physics_tick_us - dart_tick - servo_tick,
        "sensors_and_checks": sensors_us,
        "read_frame": hal["read_us"],
        "write_clamps": hal["write_us"],
    }
    breakdown["other"] = tick_us - sum(breakdown.values())
    return {
        "sim_seconds": sim,
        "physics_dt_s": backend.config.step,
        "dart_step_us": phys["dart_step_us"],
        "dart_only_real_time_factor": 1e6 * TICK / dart_tick,
        "physics_real_time_factor": 1e6 * TICK / physics_tick_us,
        "real_time_factor": sim / hal["wall"],
        "real_time_factor_with_controller": sim / with_controller["wall"],
        "servo_model": backend.config.servo_model,
        "wall_real_time_factor": sim / (hal["clock_wall"] * ticks / max(1, ticks // chunks)),
        "tick_us": tick_us,
        "python_us_per_tick": tick_us - dart_tick,  # everything but DART's world.step
        "breakdown_us_per_tick": breakdown,
        "sensors_us_per_tick": {
            "fetch_and_checks": parts["fetch_and_checks_us"],
            "sole_sensors": parts["sole_sensors_us"],
            "imu_torso_contacts": sensors_us - parts["fetch_and_checks_us"]
            - parts["sole_sensors_us"],
        },
        "timing": f"thread CPU time, fastest of {chunks} chunks per timing",
        "load_average": os.getloadavg()[0],
        "cpus": os.cpu_count(),
    }


def format_report(out: dict) -> str:
    """The figures of :func:`measure` as a few lines of text."""
    lines = [
        f"DART HOAP-2, {out['servo_model']} servo at {out['physics_dt_s'] * 1e3:.1f} ms, "
        f"{out['sim_seconds']:.1f} s "
        f"simulated per timing (load average {out['load_average']:.2f}, "
        f"{out['cpus']} CPUs)",
        f"  DART world.step:    {out['dart_step_us']:.1f} us/step  "
        f"(real-time factor {out['dart_only_real_time_factor']:.2f})",
        f"  physics + servo:    real-time factor {out['physics_real_time_factor']:.2f}",
        f"  HAL in the loop:    real-time factor {out['real_time_factor']:.2f} "
        f"({out['tick_us']:.0f} us/tick; wall clock {out['wall_real_time_factor']:.2f})",
        f"  + controller:       real-time factor "
        f"{out['real_time_factor_with_controller']:.2f}",
        "  where a tick goes [us of CPU] (other: call overhead and cache misses of the",
        f"  interleaved loop; all but DART: {out['python_us_per_tick']:.0f} us):",
    ]
    lines += [f"    {name:20s} {us:7.1f}" for name, us in out["breakdown_us_per_tick"].items()]
    lines.append("  of which sensors_and_checks:")
    lines += [f"      {name:18s} {us:7.1f}" for name, us in out["sensors_us_per_tick"].items()]
    return "\n".join(lines)
