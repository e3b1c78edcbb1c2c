"""A policy node for the hand-over tests that withholds some decisions.

``python withholding_policy.py --connect ENDPOINT --policy learned.npz --withhold 550,600
[--lifetime S]`` runs the feedback policy node but sends no command for the decisions at
the given task ticks, so the robot's stream goes stale (a hold) and then resumes. It exits
on SIGTERM or after ``--lifetime`` seconds (never outliving the test).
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


class WithholdingPolicy(PolicyNode):
    """The feedback policy node, silent at the decisions in ``withhold`` (task ticks)."""

    def __init__(self, *args, withhold: frozenset[int], **kwargs):
        super().__init__(*args, **kwargs)
        self.withhold, self.withheld = withhold, 0

    def _on_state(self, state: RobotState) -> None:
        with self._lock:  # the decision this state would answer, as PolicyNode finds it
            due = self.first <= self._next <= state.tick < self.end
            decision = self.first + (state.tick - self.first) // self.every * self.every
            if due and decision in self.withhold:
                self._next = decision + self.every
                self.withheld += 1
                return
        super()._on_state(state)


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--connect", required=True)
    p.add_argument("--policy", type=Path, required=True)
    p.add_argument("--withhold", default="", help="task ticks of the decisions not answered")
    p.add_argument("--lifetime", type=float, default=90.0)
    args = p.parse_args()
    signal.alarm(int(args.lifetime) + 1)
    withhold = frozenset(int(t) for t in args.withhold.split(",") if t)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    with Bus(make_config(listen=[], connect=[args.connect]), "hoap2") as bus:
        node = WithholdingPolicy(bus, load_learned(args.policy), withhold=withhold)
        node.run(args.lifetime, stop)
    print(f"withheld {node.withheld}", file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
