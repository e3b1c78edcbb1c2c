"""An intruder on the robot's bus, for the probes of issue 22 (a plain Zenoh peer, no
certificate, its own session).

``python intruder.py --connect ROBOT_EP [--sniff POLICY_EP] [--flood RATE --for S]
[--lifetime S]``:

- as soon as the robot node's command subscriber matches: one command answering
  ``observed_tick = 2**64 - 1`` at full speed (once this pinned the command slot), a fake
  robot liveliness token and a fake status queryable (a finalized robot); prints
  ``pinned <its zid>`` on stderr;
- with ``--sniff``: linked to the policy node too (as gossip would link it on a shared
  LAN), for each of the policy's commands it sees, six attacks at full speed: the same bytes
  again under the policy's own source info (a replay), the policy's source with a seq far
  ahead, with the next seq but stamped an hour ago, with the next seq but answering a state
  500 ticks old, and the command under its own session and with no source info at all;
  prints ``attacks N`` at the end;
- with ``--flood RATE --for S``: RATE command payloads a second for S seconds (garbage,
  commands of its own session, forged replays), then ``flooded N`` on stderr.
"""

from __future__ import annotations

import argparse
import dataclasses
import signal
import sys
import threading
import time

import zenoh

from hoapstack.deploy.bus import Bus, make_config
from hoapstack.deploy.command_gate import source_info
from hoapstack.deploy.messages import ComVelocityCommand, Status
from hoapstack.deploy.validate import receive

PIN = 2 ** 64 - 1


def say(*words: object) -> None:
    print(*words, file=sys.stderr, flush=True)


class Intruder:
    def __init__(self, bus: Bus):
        self.bus, self.k = bus, bus.keys
        self.zid = str(bus.session.zid())
        self.pub = bus.publisher(self.k.cmd_com_velocity, ComVelocityCommand)
        self.seq = 0
        self.attacks = 0
        self._lock = threading.Lock()

    def own(self, velocity: float, tick: int, stamp: float | None = None) -> None:
        """A valid command of this session (source info: its own publisher)."""
        with self._lock:
            self.seq += 1
            seq = self.seq
        cmd = ComVelocityCommand(self.k.robot_id, seq, time.time() if stamp is None else stamp,
                                 velocity, 0.001, tick, 0.0)
        self.pub.put(cmd.encode(), source_info=source_info(self.pub, seq))

    def pin_and_pose(self) -> tuple[object, object]:
        """The pin command, a fake robot token and a fake status queryable."""
        self.own(0.2, PIN)
        fake = Status(self.k.robot_id, 1, time.time(), lifecycle=4, mode=2, tick_rate=1.0,
                      overruns=0, health=0, link_frames=0, link_errors=0, link_timeouts=0,
                      commands_rejected=0, commands_stale=0).encode()
        token = self.bus.token(self.k.alive_robot)
        status = self.bus.session.declare_queryable(
            self.k.status, lambda q: q.reply(self.k.status, fake))
        return token, status

    def on_policy_command(self, sample: zenoh.Sample) -> None:
        """Six attacks on each command of the policy seen (module docstring)."""
        try:
            self._attack(sample)
        except Exception as e:  # a broken probe must show, not pass silently
            say("attack failed:", repr(e))

    def _attack(self, sample: zenoh.Sample) -> None:
        src = sample.source_info
        if src is None or str(src.source_id.zid) == self.zid:
            return
        data = sample.payload.to_bytes()
        cmd = receive(ComVelocityCommand, data, robot_id=self.k.robot_id)
        policy_id, s = src.source_id, cmd.seq
        put = self.pub.put

        def forged(**change: object) -> None:
            c = dataclasses.replace(cmd, velocity=0.2, **change)
            put(c.encode(), source_info=zenoh.SourceInfo(policy_id, c.seq & 0xFFFF_FFFF))

        put(data, source_info=zenoh.SourceInfo(policy_id, s))          # replay: seq
        forged(seq=s + 2 ** 40)                                         # seq far ahead
        forged(seq=s + 1, stamp=time.time() - 3600.0)                   # an hour old: stamp
        forged(seq=s + 1, observed_tick=max(0, cmd.observed_tick - 500))  # tick_old
        self.own(0.2, cmd.observed_tick)                                # another session
        self.bus.session.put(self.k.cmd_com_velocity,                   # no source info
                             dataclasses.replace(cmd, velocity=0.2).encode())
        with self._lock:
            self.attacks += 1

    def flood(self, rate: float, seconds: float) -> int:
        """``rate`` payloads a second for ``seconds``, paced in batches of 1 ms: garbage, a
        command of its own session, a command without source info (encoded once: the
        sender's own cost must not set the rate)."""
        cmd = ComVelocityCommand(self.k.robot_id, 1, time.time(), 0.2, 0.001, 0, 0.0).encode()
        mine = source_info(self.pub, 1)
        payloads = ((b"\x00\x01\x00\x00garbage", None), (cmd, mine), (cmd, None))
        n, t0, put = 0, time.monotonic(), self.pub.put
        while (now := time.monotonic()) - t0 < seconds:
            due = int((now - t0) * rate)
            while n < due:
                data, info = payloads[n % 3]
                put(data, source_info=info)
                n += 1
            time.sleep(0.001)
        return n


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--connect", required=True, help="the robot node's endpoint")
    p.add_argument("--sniff", help="the policy node's endpoint")
    p.add_argument("--robot-id", default="hoap2")
    p.add_argument("--flood", type=float, default=0.0, help="payloads per second")
    p.add_argument("--for", dest="seconds", type=float, default=10.0)
    p.add_argument("--lifetime", type=float, default=90.0)
    args = p.parse_args()
    signal.alarm(int(args.lifetime) + 1)  # never outlive the test
    config = make_config(listen=[], connect=[args.connect] + ([args.sniff] if args.sniff else []))
    config.insert_json5("connect/retry", "{period_init_ms: 50, period_max_ms: 100}")
    with Bus(config, args.robot_id) as bus:
        me = Intruder(bus)
        deadline = time.monotonic() + args.lifetime
        while not me.pub.matching_status.matching and time.monotonic() < deadline:
            time.sleep(0.01)
        kept = me.pin_and_pose()
        say("pinned", me.zid)
        # remote samples only: its own forged puts carry the policy's source info too
        sub = bus.session.declare_subscriber(bus.keys.cmd_com_velocity, me.on_policy_command,
                                             allowed_origin=zenoh.Locality.REMOTE) \
            if args.sniff else None
        if args.flood > 0:
            say("flooding")
            say("flooded", me.flood(args.flood, args.seconds))
        stop = threading.Event()
        signal.signal(signal.SIGTERM, lambda *_: stop.set())
        while not stop.wait(0.05) and time.monotonic() < deadline:
            pass
        say("attacks", me.attacks)
        del sub, kept
    return 0


if __name__ == "__main__":
    sys.exit(main())
