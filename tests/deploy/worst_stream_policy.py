"""A policy node for the governor tests that sends the worst stream inside the bounds.

``python worst_stream_policy.py --connect ENDPOINT --policy learned.npz [--lifetime S]``
answers every decision of the learned task as the policy node does, but with +v_max along
psi for the first half of the decisions and -v_max for the second half: full speed
forward, then full speed back across the support polygon, every command valid. Unchecked,
0.7 s of it carries the CoM out of the polygon. It exits on SIGTERM or after
``--lifetime`` seconds (never outliving the test).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path

from hoapstack.deploy.bus import Bus, make_config
from hoapstack.deploy.messages import RobotState
from hoapstack.deploy.nodes.policy import PolicyNode
from hoapstack.learning.export import load_learned


class WorstStreamPolicy(PolicyNode):
    """The policy node with +v_max, then -v_max (halfway through the decisions)."""

    def velocity(self, state: RobotState) -> float:
        return self.v_max if state.tick < (self.first + self.end) // 2 else -self.v_max


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--connect", required=True)
    p.add_argument("--policy", type=Path, required=True)
    p.add_argument("--lifetime", type=float, default=90.0)
    args = p.parse_args()
    signal.alarm(int(args.lifetime) + 1)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    with Bus(make_config(listen=[], connect=[args.connect]), "hoap2") as bus:
        node = WorstStreamPolicy(bus, load_learned(args.policy))
        node.run(args.lifetime, stop)
    print(f"sent {node.sent}", file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
