"""The command gate: which valid commands the robot obeys (issue 22, item 2).

:func:`~hoapstack.deploy.validate.receive` asks whether a payload is a well-formed command
within bounds. The gate asks whether *this robot, now* should obey it, from facts the
payload alone does not hold: who sent it, what the sender sent before, which states the
robot has published and the robot's clock. Every rule rejects with a
:class:`~hoapstack.deploy.errors.Reject` code, so the robot counts it in
``commands_rejected_by`` like any other rejection, and never acts on it.

The rules, in the order they are checked (:class:`GateRules` holds the numbers):

1. **Sender** (``sender``). A command must say who sent it: Zenoh's source info of the
   sample (session id ``zid`` and the publisher's entity id; the policy node's publisher
   sets it, :func:`source_info`). The first command that passes every rule *binds* the
   robot to its session for the run; from then on a command from any other session is
   rejected. At binding the session must be a peer directly connected to the robot
   (``Session.info().links()``, a fact the transport established, not the payload), and
   its link's authentication identifier is recorded with the binding (under mutual TLS,
   what Zenoh took from the peer's certificate; ``None`` on plain TCP). Once bound, this
   rule runs before the payload is even decoded (:meth:`CommandGate.screen`), so another
   session's payloads are all counted ``sender``, whatever else is wrong with them.
2. **Tick** (``tick_ahead``, ``tick_old``). ``observed_tick`` must name a state the robot
   has published: not above the newest published task tick P (a sender cannot answer the
   future, so ``2**64 - 1`` can never pin the command slot), and not below
   P - ``max_age_decisions`` * ``decision_ticks`` (2 decisions = 100 ticks = 100 ms at the
   paper's 50 ms decisions: the staleness watchdog's timeout; an answer to an older state
   was decided on an observation the robot has moved past).
3. **Seq** (``seq``). Per sender, ``seq`` must rise: last < seq <= last + ``max_seq_step``
   (100: 5 s of decisions at 20 Hz; the policy numbers its commands 1, 2, 3, ... and sends
   one per decision, so a gap is lost commands). A replay or a lower seq is rejected, and
   so is a jump too far ahead, which would otherwise lock the real sender out as the
   largest ``observed_tick`` once did.
4. **Stamp** (``stamp``). The sender's ``stamp`` (its wall clock) is compared with the
   robot's wall clock at receipt: d = stamp - now. At binding the offset d0 = d is taken
   (the hosts need not be synchronised) and must be within ``max_clock_offset`` (60 s:
   a command stamped an hour ago never binds); afterwards |d - d0| <= ``stamp_tolerance``
   (0.5 s: transit on a LAN takes milliseconds; a command that spent half a second on the
   way is five times the stale timeout).

What the binding defends against: a second sender (a second policy started by mistake,
one left from an earlier run, a peer that writes on the command key without forging
anything) can neither pin nor steer the robot once the real policy is bound, and a replay
of the bound sender's own commands is refused. What it does not: on a plain bus the source
info is the sender's own claim, so a peer that sniffs the policy's session id can forge it
(it still has to pass the seq, tick and stamp rules, so at best it interleaves with the
real stream, it cannot lock it out); and whoever sends the first passing command binds.
Against those the defence is the transport: mutual TLS with the ACL from ``hoapstack
certs`` (docs/security.md), under which only the policy's certificate may put on the
command key at all. Zenoh's Python API does not say which link a sample came in on, so the
certificate name recorded at binding is the one of the link to the claimed session.

Changing policy in a run is an explicit, recorded hand-over (:meth:`CommandGate.hand_over`):
no network message can do it, so a command stream cannot hand the robot to itself.

The gate is pure apart from its lock (time and the peer list are passed in), so the rules
are tested without Zenoh (``tests/deploy/security/test_gate.py``).
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from hoapstack.constants import TICK
from hoapstack.deploy.errors import PayloadRejected, Reject
from hoapstack.deploy.messages import ComVelocityCommand

MAX_BINDINGS = 16
"""Bindings kept for the summary (each is an explicit hand-over: few per run)."""


@dataclass(frozen=True)
class Sender:
    """Who sent a sample, from Zenoh's source info.

    Attributes:
        zid: the sending session's Zenoh id (hex).
        eid: the publisher's entity id in that session.
    """

    zid: str
    eid: int


def sender_of(sample: Any) -> Sender | None:
    """The :class:`Sender` of a ``zenoh.Sample``, or None when it carries no source info."""
    info = sample.source_info
    if info is None:
        return None
    return Sender(str(info.source_id.zid), int(info.source_id.eid))


def source_info(publisher: Any, seq: int) -> Any:
    """The ``source_info`` a sender passes to ``publisher.put`` for message ``seq``.

    Zenoh's source sequence number is 32 bits: it carries ``seq``'s low 32 bits (the gate
    checks the payload's own 64-bit ``seq``, never this one)."""
    import zenoh

    return zenoh.SourceInfo(publisher.id, seq & 0xFFFF_FFFF)


def link_names(session: Any) -> dict[str, str | None]:
    """Zenoh id -> authentication identifier of each peer directly linked to ``session``."""
    return {str(link.zid): link.auth_identifier for link in session.info.links()}


@dataclass(frozen=True)
class GateRules:
    """The gate's numbers (the module docstring says why each).

    Attributes:
        decision_ticks: ticks between two decisions of the task (50 at 1 kHz).
        max_age_decisions: oldest accepted answer, in decisions before the newest state.
        max_seq_step: largest accepted rise of a sender's ``seq``.
        stamp_tolerance: largest accepted drift of stamp - robot clock from the binding [s].
        max_clock_offset: largest stamp - robot clock accepted at binding [s].
    """

    decision_ticks: int = 50
    max_age_decisions: int = 2
    max_seq_step: int = 100
    stamp_tolerance: float = 0.5
    max_clock_offset: float = 60.0

    def __post_init__(self) -> None:
        if min(self.decision_ticks, self.max_age_decisions, self.max_seq_step) < 1 or not (
                0 < self.stamp_tolerance <= self.max_clock_offset):
            raise ValueError(f"gate rules must be positive: {self}")

    @classmethod
    def for_task(cls, task: dict) -> GateRules:
        """The rules for a learned file's task dict (``Learned.task``: its decision period)."""
        return cls(decision_ticks=max(1, round(task["task"]["decision_dt"] / TICK)))

    @property
    def max_age_ticks(self) -> int:
        return self.max_age_decisions * self.decision_ticks


@dataclass(frozen=True)
class Binding:
    """The policy session the robot obeys.

    Attributes:
        zid: its Zenoh session id; name: its link's authentication identifier (None if
            none, e.g. plain TCP); at_tick: the published tick when it bound; offset: its
            stamp minus the robot's clock then [s]; why: "first command" or the hand-over's
            reason.
    """

    zid: str
    name: str | None
    at_tick: int
    offset: float
    why: str

    def summary(self) -> dict[str, Any]:
        return {"zid": self.zid, "name": self.name, "at_tick": self.at_tick,
                "offset_s": round(self.offset, 6), "why": self.why}


class CommandGate:
    """Admits or rejects valid commands by the rules of the module docstring.

    Args:
        rules: the numbers.
        peers: ``() -> {zid: auth identifier}`` of the directly linked peers, asked at
            binding only (:func:`link_names` of the robot's session); None: not checked.
    """

    def __init__(self, rules: GateRules = GateRules(),
                 peers: Callable[[], dict[str, str | None]] | None = None):
        self.rules, self._peers = rules, peers
        self._lock = threading.Lock()
        self._published: int | None = None
        self._bound: Binding | None = None
        self._last_seq = 0
        self._handing_over = "first command"
        self.bindings: deque[Binding] = deque(maxlen=MAX_BINDINGS)
        """Every binding of the run, oldest first (the last :data:`MAX_BINDINGS`)."""

    # -- the robot's side ---------------------------------------------------------------
    def published(self, tick: int) -> None:
        """The robot published its state at task tick ``tick`` (call before the put)."""
        with self._lock:
            if self._published is None or tick > self._published:
                self._published = tick

    def hand_over(self, why: str) -> None:
        """Release the binding: the next command that passes the rules binds anew, recorded
        with ``why``. The robot's own decision (an operator's), never a network message's."""
        with self._lock:
            self._bound, self._last_seq, self._handing_over = None, 0, why

    @property
    def bound(self) -> Binding | None:
        with self._lock:
            return self._bound

    # -- Zenoh threads ----------------------------------------------------------------
    def screen(self, sender: Sender | None) -> None:
        """Reject before decoding what rule 1 refuses once bound (a flood from another
        session then costs no decoding); unbound, everything goes on to :meth:`admit`.

        Raises:
            PayloadRejected: code ``sender``.
        """
        bound = self._bound  # one read of a reference: no lock needed
        if bound is not None:
            self._check_sender(sender, bound)

    def admit(self, cmd: ComVelocityCommand, sender: Sender | None, now: float) -> None:
        """Return if ``cmd`` from ``sender``, received at robot wall clock ``now`` [s], is
        to be obeyed (binding if unbound); else raise.

        Raises:
            PayloadRejected: code ``sender``, ``tick_ahead``, ``tick_old``, ``seq`` or ``stamp``.
        """
        with self._lock:
            bound = self._bound
            self._check_sender(sender, bound)
            self._check_tick(cmd.observed_tick)
            if bound is None:
                assert sender is not None  # _check_sender
                self._bind(cmd, sender, now)
            else:
                self._check_seq(cmd.seq)
                self._check_stamp(cmd.stamp - now - bound.offset)
            self._last_seq = cmd.seq

    def _check_sender(self, sender: Sender | None, bound: Binding | None) -> None:
        if sender is None:
            raise PayloadRejected(Reject.SENDER, "no source info: the sending session is "
                                                 "unknown (a policy node's put sets it)")
        if bound is not None and sender.zid != bound.zid:
            raise PayloadRejected(Reject.SENDER, f"session {sender.zid} is not the bound "
                                                 f"policy session {bound.zid}")

    def _check_tick(self, tick: int) -> None:
        last = self._published
        if last is None or tick > last:
            raise PayloadRejected(Reject.TICK_AHEAD, f"observed tick {tick} is ahead of the "
                                                     f"robot's published tick {last}")
        if tick < last - self.rules.max_age_ticks:
            raise PayloadRejected(Reject.TICK_OLD, f"observed tick {tick} is more than "
                                                   f"{self.rules.max_age_decisions} decisions "
                                                   f"before the robot's tick {last}")

    def _check_seq(self, seq: int) -> None:
        last = self._last_seq
        if not last < seq <= last + self.rules.max_seq_step:
            raise PayloadRejected(Reject.SEQ, f"seq {seq} after {last} (must rise by 1 to "
                                              f"{self.rules.max_seq_step})")

    def _check_stamp(self, drift: float) -> None:
        if not abs(drift) <= self.rules.stamp_tolerance:  # NaN-safe
            raise PayloadRejected(Reject.STAMP, f"stamp drifted {drift:+.3f} s from the robot "
                                                f"clock since binding (tolerance "
                                                f"{self.rules.stamp_tolerance:g} s)")

    def _bind(self, cmd: ComVelocityCommand, sender: Sender, now: float) -> None:
        offset = cmd.stamp - now
        if not abs(offset) <= self.rules.max_clock_offset:
            raise PayloadRejected(Reject.STAMP, f"stamp {offset:+.3f} s from the robot clock "
                                                f"(at most {self.rules.max_clock_offset:g} s "
                                                f"to bind)")
        name = None
        if self._peers is not None:
            peers = self._peers()
            if sender.zid not in peers:
                raise PayloadRejected(Reject.SENDER, f"session {sender.zid} is not a peer "
                                                     f"linked to this robot")
            name = peers[sender.zid]
        assert self._published is not None  # _check_tick
        self._bound = Binding(sender.zid, name, self._published, offset, self._handing_over)
        self.bindings.append(self._bound)

    def summary(self) -> dict[str, Any]:
        """``policy_binding`` of the run summary: the bound session and every binding."""
        with self._lock:
            return {"bound": None if self._bound is None else self._bound.summary(),
                    "bindings": [b.summary() for b in self.bindings]}
