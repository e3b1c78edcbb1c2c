"""The command gate's rules, without Zenoh (deploy/command_gate.py): each rule rejects
with its code and leaves the real stream in charge."""

from __future__ import annotations

import time

import pytest

from hoapstack.deploy.command_gate import CommandGate, GateRules, Sender
from hoapstack.deploy.errors import PayloadRejected, Reject
from hoapstack.deploy.messages import ComVelocityCommand
from hoapstack.deploy.nodes.inbox import LATENCY_WINDOW, Inbox

POLICY, OTHER = Sender("aa" * 16, 7), Sender("bb" * 16, 3)
NOW = 1000.0


def cmd(seq: int, tick: int, stamp: float = NOW, velocity: float = 0.05) -> ComVelocityCommand:
    return ComVelocityCommand("hoap2", seq, stamp, velocity, 0.001, tick, tick * 1e-3)


def code(gate: CommandGate, c: ComVelocityCommand, sender: Sender | None,
         now: float = NOW) -> str | None:
    try:
        gate.admit(c, sender, now)
    except PayloadRejected as e:
        return str(e.code)
    return None


@pytest.fixture
def gate() -> CommandGate:
    g = CommandGate(GateRules(), peers=lambda: {POLICY.zid: "policy-cn", OTHER.zid: None})
    g.published(500)
    return g


def test_a_tick_ahead_of_the_robot_is_rejected_and_never_pins_the_slot(gate):
    inbox = Inbox(gate)  # stamps on the robot's wall clock: the inbox takes time.time()
    rejected, now = [], time.time()
    for c, who in ((cmd(1, 2 ** 64 - 1, now), OTHER), (cmd(1, 500, now), POLICY)):
        try:
            inbox.on_command_from(c, who)
        except PayloadRejected as e:
            rejected.append(e.code)
    assert rejected == [Reject.TICK_AHEAD]
    gate.published(550)
    inbox.on_command_from(cmd(2, 550, time.time(), velocity=-0.1), POLICY)
    assert inbox.latest is not None and inbox.latest.velocity == -0.1  # the real policy's
    assert inbox.wait_for_tick(550, 0.0) is not None


def test_before_any_state_every_command_is_ahead():
    assert code(CommandGate(), cmd(1, 0), POLICY) == "tick_ahead"


def test_an_answer_older_than_two_decisions_is_rejected(gate):
    assert code(gate, cmd(1, 399), POLICY) == "tick_old"  # 500 - 2 * 50 = 400
    assert code(gate, cmd(1, 400), POLICY) is None


def test_the_first_passing_command_binds_and_other_sessions_are_rejected(gate):
    assert code(gate, cmd(1, 500), POLICY) is None
    assert gate.bound is not None and gate.bound.zid == POLICY.zid
    assert gate.bound.name == "policy-cn" and gate.bound.at_tick == 500
    assert code(gate, cmd(2, 500), OTHER) == "sender"
    assert code(gate, cmd(2, 500), None) == "sender"  # no source info
    assert code(gate, cmd(2, 500), POLICY) is None


def test_an_unlinked_session_cannot_bind():
    g = CommandGate(peers=lambda: {POLICY.zid: None})
    g.published(10)
    assert code(g, cmd(1, 10), OTHER) == "sender" and g.bound is None
    assert code(g, cmd(1, 10), POLICY) is None


def test_seq_must_rise_by_at_most_the_step(gate):
    assert code(gate, cmd(5, 500), POLICY) is None
    assert code(gate, cmd(5, 500), POLICY) == "seq"     # a replay
    assert code(gate, cmd(4, 500), POLICY) == "seq"     # lower
    assert code(gate, cmd(2 ** 63, 500), POLICY) == "seq"  # would lock the policy out
    assert code(gate, cmd(105, 500), POLICY) is None    # +100: lost commands
    assert code(gate, cmd(106, 500), POLICY) is None


def test_stamps_are_checked_against_the_robot_clock_from_the_binding(gate):
    # the policy's host is 7 s ahead: taken at binding, then held to 0.5 s
    assert code(gate, cmd(1, 500, stamp=NOW + 7.0), POLICY) is None
    assert gate.bound is not None and gate.bound.offset == pytest.approx(7.0)
    assert code(gate, cmd(2, 500, stamp=NOW + 1.0 + 7.4), POLICY, now=NOW + 1.0) is None
    assert code(gate, cmd(3, 500, stamp=NOW + 2.0 + 7.6), POLICY, now=NOW + 2.0) == "stamp"
    assert code(gate, cmd(3, 500, stamp=NOW - 3600.0), POLICY) == "stamp"  # an hour old
    assert code(gate, cmd(3, 500, stamp=float("nan")), POLICY) == "stamp"


def test_an_hour_old_command_never_binds():
    g = CommandGate()
    g.published(10)
    assert code(g, cmd(1, 10, stamp=NOW - 3600.0), POLICY) == "stamp" and g.bound is None


def test_a_hand_over_is_explicit_and_recorded(gate):
    assert code(gate, cmd(9, 500), POLICY) is None
    gate.hand_over("operator: second policy")
    assert code(gate, cmd(1, 500), OTHER) is None  # its own seq count
    assert code(gate, cmd(10, 500), POLICY) == "sender"
    s = gate.summary()
    assert s["bound"]["zid"] == OTHER.zid and s["bound"]["why"] == "operator: second policy"
    assert [b["zid"] for b in s["bindings"]] == [POLICY.zid, OTHER.zid]


def test_rules_are_from_the_task_and_checked():
    assert GateRules.for_task({"task": {"decision_dt": 0.05}}).max_age_ticks == 100
    with pytest.raises(ValueError):
        GateRules(stamp_tolerance=0.0)


def test_the_inbox_keeps_a_bounded_latency_window():
    inbox = Inbox()
    for i in range(LATENCY_WINDOW + 500):
        inbox.on_command(cmd(i + 1, 0))
    assert len(inbox._latencies) == LATENCY_WINDOW and inbox.received == LATENCY_WINDOW + 500


def test_recorded_rejections_are_rate_limited_per_code():
    from hoapstack.deploy.nodes.inbox import RateBudget

    budget = RateBudget(per_second=20)
    taken = [budget.take("command/size", 100.0 + i * 1e-4) for i in range(1000)]
    assert sum(taken) == 20 and budget.refused == 980
    assert budget.take("command/seq", 100.5)      # another code has its own budget
    assert budget.take("command/size", 101.0)     # the next second


def test_once_bound_other_senders_are_screened_before_decoding(gate):
    gate.screen(OTHER)  # unbound: nothing is refused before the payload is read
    gate.screen(None)
    assert code(gate, cmd(1, 500), POLICY) is None
    gate.screen(POLICY)
    for who in (OTHER, None):
        with pytest.raises(PayloadRejected) as e:
            gate.screen(who)
        assert e.value.code == Reject.SENDER
