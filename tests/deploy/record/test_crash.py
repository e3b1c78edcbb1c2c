"""A recorder killed with SIGKILL leaves a readable file; ``log recover`` saves all of it."""

from __future__ import annotations

import contextlib
import os
import signal
import time

import pytest
from mcap.exceptions import EndOfFile
from mcap.reader import NonSeekingReader, make_reader

from hoapstack.commands.deployment import log as log_command
from hoapstack.deploy.record import channels as ch
from hoapstack.deploy.record.logs.info import info
from hoapstack.deploy.record.logs.reader import TruncatedRecording
from hoapstack.deploy.record.recorder import Recorder, RecorderConfig
from hoapstack.deploy.record.sink import RecordingError, SinkConfig

pytestmark = pytest.mark.timeout(60)
TICKS = 3000


def _read_until_the_end(path):
    """Messages per topic as the mcap library's sequential reader gets them, and how it ended."""
    counts: dict[str, list[int]] = {}
    with open(path, "rb") as f:
        try:
            reader = NonSeekingReader(f, validate_crcs=True)
            for _, channel, message in reader.iter_messages(log_time_order=False):
                counts.setdefault(channel.topic, []).append(message.sequence)
        except EndOfFile:
            return counts, "truncated"
    return counts, "complete"


@pytest.fixture(params=["process", "feeder"])
def killed(request, tmp_path, model, mock_ticks):
    """A recording whose child was SIGKILLed after some chunks were written."""
    path = tmp_path / "killed.mcap"
    ticks = mock_ticks(TICKS)
    config = RecorderConfig(mode=request.param, sink=SinkConfig(chunk_seconds=0.2))
    rec = Recorder(path, model, config)
    rec.start()
    try:
        for frame, cmd, applied in ticks[:1500]:
            rec.tick(frame, cmd, applied)
        deadline = time.monotonic() + 20.0
        # until the child has closed a few chunks (what a reader sees of the file)
        while len(_read_until_the_end(path)[0].get(ch.JOINTS, ())) < 600 \
                and time.monotonic() < deadline:
            time.sleep(0.05)
        for frame, cmd, applied in ticks[1500:]:
            rec.tick(frame, cmd, applied)
        os.kill(rec.pid, signal.SIGKILL)  # mid-run: the ring still holds rows
        with pytest.raises(RecordingError, match="recorder process ended"):
            rec.close()
    finally:
        with contextlib.suppress(RecordingError):
            rec.close()  # stops the child whatever happened above (bounded wait)
    return path


def test_killed_recording_reads_up_to_its_last_complete_chunk(killed):
    counts, ending = _read_until_the_end(killed)
    assert ending == "truncated"
    n = len(counts[ch.JOINTS])
    assert 0 < n < TICKS
    for topic in ch.TICK_TOPICS:
        # whole chunks only: the three tick channels stop at the same tick, with no hole
        assert counts[topic] == list(range(n)), topic
    with pytest.raises(TruncatedRecording, match="log recover"):
        info(killed)


def test_recover_writes_an_indexed_copy_of_everything_that_survived(killed, tmp_path):
    counts, _ = _read_until_the_end(killed)
    out = tmp_path / "saved.mcap"
    parser_args = type("Args", (), {"file": str(killed), "output": str(out), "json": False})
    assert log_command.run_recover(parser_args) == 0
    with open(out, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes  # indexed
        saved: dict[str, list[int]] = {}
        for _, channel, message in reader.iter_messages(log_time_order=False):
            saved.setdefault(channel.topic, []).append(message.sequence)
        assert [a.name for a in reader.iter_attachments()] == ["robot_description.urdf"]
        assert {m.name for m in reader.iter_metadata()} == {"recording", "configuration"}
    assert saved == counts  # nothing before the last complete chunk lost
    summary_info = info(out)
    assert summary_info["gaps"] == 0
    assert {c["topic"] for c in summary_info["channels"]} >= set(ch.TICK_TOPICS)
