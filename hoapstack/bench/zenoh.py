"""What the Zenoh bus costs between two processes on this host (``hoapstack bench zenoh``).

Example::

    from hoapstack.bench.zenoh import format_report, measure
    print(format_report(measure(states=5000)))

Two parts, both over real Zenoh sessions on loopback, each side its own process:

1. **Wire**: a child process plays the robot: a 1 kHz loop publishing ``states``
   :class:`~hoapstack.deploy.messages.RobotState` (paced by ``perf_counter``, sleeping then
   spinning) while it receives the commands this process sends every 5 ms (a
   :class:`~hoapstack.deploy.messages.ComVelocityCommand`, four times the deploy rate).
   Figures: command latency policy -> robot (``time.time()`` at receipt minus the
   command's stamp; one clock on one host) p50/p99/max [us]; ``lost``: states published
   and not received here; the child loop's ``overruns`` (a tick started more than 1 ms
   late) and their fraction. ``rt_priority`` runs that loop under SCHED_FIFO (as a robot
   host would, ``--rt-priority`` of the serial backend) when the system permits it; the
   figures say whether it did.
2. **Deploy**: ``hoapstack deploy --role both`` on DART, realtime, for ``deploy_seconds``
   of robot clock: the robot node's own ``overruns`` out of its ticks, ``tick_rate``.
   DART runs below 1 kHz on a 2-core machine, so there nearly every tick is an overrun:
   the figure says what the simulated robot costs, the wire part what the bus costs.

Goals (printed, never asserted): p99 <= 2 ms, zero lost, overruns <= 0.1 %.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

GOAL_P99_US, GOAL_LOST, GOAL_OVERRUN_FRACTION = 2000.0, 0, 0.001
COMMAND_PERIOD = 0.005  # s between commands in the wire part


def _stats(us: list[float]) -> dict[str, float]:
    a = np.asarray(us, dtype=float)
    if a.size == 0:
        return {"p50": float("nan"), "p99": float("nan"), "max": float("nan")}
    return {"p50": round(float(np.percentile(a, 50)), 1),
            "p99": round(float(np.percentile(a, 99)), 1), "max": round(float(a.max()), 1)}


def measure_wire(states: int = 5000, timeout: float = 60.0,
                 rt_priority: int | None = None) -> dict:
    """Part 1 (module docstring): this process is the policy, a child the robot (under
    SCHED_FIFO at ``rt_priority`` if given and permitted)."""
    from hoapstack.deploy.bus import Bus, make_config
    from hoapstack.deploy.messages import ComVelocityCommand, RobotState
    from hoapstack.deploy.nodes.launch import free_port

    ep = f"tcp/127.0.0.1:{free_port()}"
    seen: set[int] = set()
    with Bus(make_config(listen=[ep]), "bench") as bus:
        sub = bus.subscribe(bus.keys.state, RobotState, lambda s: seen.add(s.seq))
        pub = bus.publisher(bus.keys.cmd_com_velocity, ComVelocityCommand)
        rt = ["--rt-priority", str(rt_priority)] if rt_priority is not None else []
        child = subprocess.Popen([sys.executable, "-m", "hoapstack.bench.zenoh", "--child", ep,
                                  "--states", str(states), *rt], stdin=subprocess.DEVNULL,
                                 stdout=subprocess.PIPE, text=True)
        try:
            deadline, seq = time.monotonic() + timeout, 0
            while child.poll() is None and time.monotonic() < deadline:
                seq += 1
                cmd = ComVelocityCommand("bench", seq, time.time(), velocity=0.01,
                                         decision_time=0.0, observed_tick=seq, observed_t=0.0)
                pub.put(cmd.encode())
                time.sleep(COMMAND_PERIOD)
            out, _ = child.communicate(timeout=max(1.0, deadline - time.monotonic()))
        finally:
            if child.poll() is None:
                child.kill()
                child.communicate(timeout=10)
        del sub
    lines = [ln for ln in out.splitlines() if ln.startswith("{")]
    if not lines:
        raise RuntimeError(f"the bench child exited with code {child.returncode}, no figures")
    got = json.loads(lines[-1])
    received = len(seen & set(range(1, states + 1)))
    ticks = max(1, int(got["ticks"]))
    return {"command_latency_us": _stats(got["latency_us"]), "commands": len(got["latency_us"]),
            "states_published": int(got["ticks"]), "states_received": received,
            "lost": int(got["ticks"]) - received, "loop_overruns": int(got["overruns"]),
            "loop_overrun_fraction": got["overruns"] / ticks,
            "loop_late_us": got["late_us"], "loop_scheduling": got["scheduling"]}


def measure_deploy(policy: Path, seconds: float = 3.0) -> dict:
    """Part 2: both deploy nodes on DART (realtime) with ``policy`` (a learned.npz) for
    ``seconds`` of robot clock; the robot node's loop figures."""
    from hoapstack.deploy.nodes.launch import DeployPlan, run_both
    from hoapstack.deploy.nodes.robot import RobotNodeConfig

    out = run_both(DeployPlan(Path(policy), robot=RobotNodeConfig(duration=seconds)))
    robot_ticks = max(1, int(out["robot_ticks"]))  # ramp, settle, task and stop
    return {"ticks": int(out["ticks"]), "robot_ticks": robot_ticks,
            "overruns": int(out["overruns"]),
            "overrun_fraction": out["overruns"] / robot_ticks, "tick_rate": out["tick_rate"],
            "commands_received": out["commands_received"], "fell": out["fell"]}


def measure(states: int = 5000, deploy_seconds: float = 3.0,
            policy: Path | None = Path("examples/learned.npz"),
            rt_priority: int | None = None) -> dict:
    """Both parts; ``deploy_seconds`` = 0 or no ``policy`` skips the deploy;
    ``rt_priority``: the wire part's robot loop under SCHED_FIFO."""
    out: dict = {"wire": measure_wire(states, rt_priority=rt_priority)}
    if deploy_seconds > 0 and policy is not None:
        out["deploy"] = measure_deploy(policy, deploy_seconds)
    out["goals"] = {"command_latency_p99_us": GOAL_P99_US, "lost": GOAL_LOST,
                    "overrun_fraction": GOAL_OVERRUN_FRACTION}
    out["load_average"] = list(os.getloadavg())
    return out


def format_report(out: dict) -> str:
    w, lat = out["wire"], out["wire"]["command_latency_us"]
    lines = [f"command latency policy -> robot ({w['commands']} commands, every "
             f"{COMMAND_PERIOD * 1e3:g} ms): p50 {lat['p50']} us, p99 {lat['p99']} us, "
             f"max {lat['max']} us (goal p99 <= {GOAL_P99_US:g} us)",
             f"states at 1 kHz: {w['states_published']} published, {w['states_received']} "
             f"received, lost {w['lost']} (goal {GOAL_LOST})",
             f"1 kHz publisher loop ({w['loop_scheduling']}): {w['loop_overruns']} overruns "
             f"({w['loop_overrun_fraction']:.3%}; goal <= {GOAL_OVERRUN_FRACTION:.1%})"]
    if "deploy" in out:
        d = out["deploy"]
        lines.append(f"robot node on DART with the policy node: {d['overruns']} overruns of "
                     f"{d['ticks']} ticks ({d['overrun_fraction']:.1%}), {d['tick_rate']:.0f} "
                     "ticks/s (DART's speed, not the bus's)")
    lines.append(f"load average {', '.join(f'{v:.2f}' for v in out['load_average'])}")
    return "\n".join(lines)


# -- the child: the robot side of the wire part --------------------------------------------
def _scheduling(rt_priority: int | None) -> str:
    """Ask for SCHED_FIFO at ``rt_priority`` (None: keep normal scheduling); what we got."""
    if rt_priority is None:
        return "normal scheduling"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(rt_priority))
    except OSError as err:  # no CAP_SYS_NICE / rtprio limit: run on, and say so
        return f"normal scheduling (SCHED_FIFO {rt_priority} refused: {err.strerror})"
    return f"SCHED_FIFO {rt_priority}"


def _child(endpoint: str, states: int, rt_priority: int | None = None) -> int:
    from hoapstack.deploy.bus import Bus, make_config
    from hoapstack.deploy.messages import ComVelocityCommand, RobotState

    scheduling = _scheduling(rt_priority)
    latency: list[float] = []
    with Bus(make_config(listen=[], connect=[endpoint]), "bench") as bus:
        def on_command(cmd: ComVelocityCommand) -> None:
            latency.append((time.time() - cmd.stamp) * 1e6)

        sub = bus.subscribe(bus.keys.cmd_com_velocity, ComVelocityCommand, on_command)
        pub = bus.publisher(bus.keys.state, RobotState)
        deadline = time.monotonic() + 30
        # zenoh's stub types matching_status as a bool; it is a MatchingStatus
        while not pub.matching_status.matching and time.monotonic() < deadline:  # type: ignore[attr-defined]
            time.sleep(0.01)
        time.sleep(0.2)  # the parent's commands flowing too
        zeros3, q = (0.0,) * 3, (0.0,) * 21
        late, overruns, t0 = [], 0, time.perf_counter()
        for k in range(states):
            due = t0 + k * 1e-3
            while (left := due - time.perf_counter()) > 0:
                if left > 3e-4:
                    time.sleep(left - 2e-4)
            lag = time.perf_counter() - due
            late.append(lag * 1e6)
            overruns += lag > 1e-3
            msg = RobotState("bench", k + 1, time.time(), t=k * 1e-3, tick=k, com=zeros3,
                             com_velocity=zeros3, zmp=(0.0, 0.0), q=q, health=0, lifecycle=2,
                             mode=1)
            pub.put(msg.encode())
        time.sleep(0.3)  # the last states and commands in flight
        del sub
    print(json.dumps({"ticks": states, "overruns": overruns, "latency_us": latency,
                      "late_us": _stats(late), "scheduling": scheduling}), flush=True)
    return 0


if __name__ == "__main__":
    parser = argparse.ArgumentParser()
    parser.add_argument("--child", required=True)
    parser.add_argument("--states", type=int, default=5000)
    parser.add_argument("--rt-priority", type=int)
    a = parser.parse_args()
    sys.exit(_child(a.child, a.states, a.rt_priority))
