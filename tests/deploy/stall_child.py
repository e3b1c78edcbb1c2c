"""A robot node whose control loop hangs once (the test double of a stalled loop).

Run as ``python stall_child.py STALL_AT RELEASE deploy-args...``: registers the backend
``dart-stall`` (DART, but the loop blocks after robot tick STALL_AT, *between* two backend
calls, as a loop stuck in its own code would, until the file RELEASE exists, 120 s at most),
then runs ``hoapstack deploy`` with the given arguments. It prints ``stalled at N`` on stderr
when the block begins and ``resumed`` when it ends.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from hoapstack.hal.dart.backend import DartBackend
from hoapstack.hal.registry import register


class StallingDart(DartBackend):
    """DART whose caller hangs once, right after the step of robot tick ``STALL_AT``."""

    name = "dart-stall"
    stall_at = 0
    release = Path("release")

    def step(self) -> None:
        super().step()  # the backend's lock is released: the e-stop guard can get in
        if self.ticks == self.stall_at:
            print(f"stalled at {self.ticks}", file=sys.stderr, flush=True)
            deadline = time.monotonic() + 120
            while not self.release.exists() and time.monotonic() < deadline:
                time.sleep(0.01)  # a hung loop: no tick, no backend call
            print("resumed", file=sys.stderr, flush=True)


if __name__ == "__main__":
    StallingDart.stall_at, StallingDart.release = int(sys.argv[1]), Path(sys.argv[2])
    register("dart-stall", "__main__:StallingDart")
    from hoapstack.cli import main

    sys.exit(main(["deploy", *sys.argv[3:]]))
