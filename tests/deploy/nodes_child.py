"""A third Zenoh node for the deploy tests: injects bad payloads at the robot node.

``python nodes_child.py --connect ENDPOINT [--robot-id ID] [--lifetime S]`` publishes, every
20 ms until killed (or ``--lifetime``): garbage bytes, a RobotState on the command key (the
wrong schema), a command of an unknown schema version, another robot's command, an
out-of-bounds and a NaN command (both answering every tick, so a robot that acted on them
would change its run), and another robot's EStop. It prints ``ready`` on stderr once the robot
node's command subscriber matched.
"""

from __future__ import annotations

import argparse
import signal
import struct
import sys
import time

from hoapstack.deploy.bus import Bus, make_config
from hoapstack.deploy.messages import ComVelocityCommand, EStop, RobotState

ANY_TICK = 2 ** 40  # answers every decision: acted on, it would be used at once


def payloads(robot_id: str, seq: int) -> list[bytes]:
    now = time.time()
    good = ComVelocityCommand(robot_id, seq, now, 0.1, 0.001, ANY_TICK, 0.0).encode()
    version = bytearray(good)
    version[36:38] = struct.pack("<H", 7)  # schema_version: 4 + 32 bytes in, for "hoap2"
    nan = bytearray(good)
    nan[44:52] = struct.pack("<d", float("nan"))  # the velocity field, 4 + 40 bytes in
    state = RobotState(robot_id, seq, now, 0.0, 0, (0.0,) * 3, (0.0,) * 3, (0.0,) * 2,
                       (0.0,) * 21, 0, 2, 1).encode()
    return [b"\x00\x01\x00\x00garbage", state, bytes(version), bytes(nan),
            ComVelocityCommand("other", seq, now, 0.1, 0.001, ANY_TICK, 0.0).encode(),
            ComVelocityCommand(robot_id, seq, now, 0.5, 0.001, ANY_TICK, 0.0).encode()]


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--connect", required=True)
    p.add_argument("--robot-id", default="hoap2")
    p.add_argument("--lifetime", type=float, default=60.0)
    args = p.parse_args()
    signal.alarm(int(args.lifetime) + 1)  # never outlive the test
    with Bus(make_config(listen=[], connect=[args.connect]), args.robot_id) as bus:
        cmd = bus.publisher(bus.keys.cmd_com_velocity, ComVelocityCommand)
        stop = bus.publisher(bus.keys.estop, EStop)
        deadline = time.monotonic() + args.lifetime
        while not cmd.matching_status.matching and time.monotonic() < deadline:
            time.sleep(0.01)
        print("ready", file=sys.stderr, flush=True)
        seq = 0
        while time.monotonic() < deadline:
            seq += 1
            for data in payloads(args.robot_id, seq):
                cmd.put(data)
            stop.put(EStop("other", seq, time.time(), source="injector", reason="x").encode())
            time.sleep(0.02)
    return 0


if __name__ == "__main__":
    sys.exit(main())
