"""The staleness watchdog, in simulated time (no sleeping)."""

from __future__ import annotations

import math

import pytest

from hoapstack.deploy.watchdog import StalenessWatchdog

TICK = 0.001


def test_stale_before_the_first_command_and_not_counted():
    w = StalenessWatchdog()
    assert w.age(5.0) == math.inf
    assert not w.check(0.0) and not w.check(1.0)
    assert w.stale_events == 0


def test_fresh_until_the_timeout_then_one_stale_event():
    w = StalenessWatchdog(timeout=0.125)   # binary-exact times, so "exactly" is exact
    w.feed(1.0)
    assert w.check(1.0) and w.check(1.125)  # exactly timeout old: still fresh
    assert not w.check(1.126)
    assert not w.check(1.2) and not w.check(5.0)
    assert w.stale_events == 1             # one transition, however long it stays stale
    w.feed(5.0)
    assert w.check(5.0) and w.fresh


def test_a_50_ms_stream_with_one_dropout():
    """Commands every 50 ms; a 300 ms gap; ticks at 1 kHz in between."""
    w = StalenessWatchdog()
    sends = [i * 0.05 for i in range(10)] + [0.75 + i * 0.05 for i in range(10)]
    fresh_ticks, k = 0, 0
    for i in range(1400):
        now = i * TICK
        while k < len(sends) and sends[k] <= now:
            w.feed(sends[k])
            k += 1
        fresh_ticks += w.check(now)
    assert w.stale_events == 2  # the gap, and the end of the stream
    # stale after 0.45 + 0.1 until 0.75, and after 1.2 + 0.1 until the end at 1.4 [ms]
    assert 1400 - fresh_ticks == pytest.approx(200 + 100, abs=2)


def test_an_older_receipt_does_not_refresh():
    w = StalenessWatchdog(timeout=0.1)
    w.feed(1.0)
    w.feed(0.5)
    assert w.last == 1.0


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_bad_timeouts(bad):
    with pytest.raises(ValueError):
        StalenessWatchdog(bad)
