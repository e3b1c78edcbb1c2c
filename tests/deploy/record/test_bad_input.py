"""Bad recordings give one-line errors naming the problem; lost ticks show as gaps."""

from __future__ import annotations

import argparse
import shutil

import pytest

from hoapstack.cli import _Parser
from hoapstack.commands.deployment import log as log_command
from hoapstack.deploy.record import channels as ch
from hoapstack.deploy.record.log_messages import JointTick
from hoapstack.deploy.record.logs.export import load_arrays
from hoapstack.deploy.record.logs.info import info
from hoapstack.deploy.record.logs.reader import (
    CorruptRecording,
    ModelMismatch,
    NotMcap,
    TruncatedRecording,
    UnknownSchemaVersion,
)
from hoapstack.deploy.record.recorder import Recorder, RecorderConfig
from hoapstack.deploy.record.sink import McapSink, SinkConfig
from hoapstack.deploy.record.tap import recording
from hoapstack.exceptions import HoapError
from hoapstack.hal.capabilities import lock_stepped
from hoapstack.hal.registry import make_backend
from hoapstack.runtime.loop import TickLoop

pytestmark = pytest.mark.timeout(60)


def _run(argv: list[str]) -> int:
    parser = _Parser(prog="hoapstack")
    log_command.register(parser.add_subparsers(dest="command", parser_class=_Parser))
    args = parser.parse_args(argv)
    return args.func(args)


def _one_line(err: pytest.ExceptionInfo) -> str:
    text = str(err.value)
    assert isinstance(err.value, HoapError) and "\n" not in text
    return text


def _tiny(path, metadata=None, version_line=None, skip_at=None, n=20):
    """A small complete recording written by the sink: n JointTicks, one gap if asked."""
    meta = metadata or {"recording": {"recording_version": "1", "robot_id": "hoap2",
                                      "urdf_sha256": "0" * 64}}
    sink = McapSink(path, SinkConfig(), meta, [])
    definition = JointTick.definition()
    if version_line:
        definition = version_line + definition.split("\n", 1)[1]
    sink.channel(ch.JOINTS, JointTick.NAME, definition)
    for k in range(n):
        if k == skip_at:
            sink.skip(ch.JOINTS, 3)
            continue
        msg = JointTick("hoap2", k, k * 1e-3, k * 1e-3, k, *([(0.0,) * 21] * 5))
        sink.write(ch.JOINTS, k * 1_000_000, msg.encode())
    sink.close()
    return path


def test_not_mcap_and_missing_files(tmp_path):
    text = tmp_path / "notes.mcap"
    text.write_text("hello\n")
    with pytest.raises(NotMcap) as err:
        _run(["log", "info", str(text)])
    assert "not an MCAP file" in _one_line(err)
    with pytest.raises(NotMcap, match="no such file"):
        _run(["log", "plot", str(tmp_path / "none.mcap")])


def _chunk_middle(path) -> int:
    """The byte in the middle of the file's largest chunk, where its CRC covers what the
    zeros hit. With the file's middle instead the test failed in 1-2 runs of 6 (not every
    byte of a file is checked: a message index between chunks, for one, is not read by a
    streaming reader)."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    big = max(chunks, key=lambda c: c.chunk_length)
    return big.chunk_start_offset + big.chunk_length // 2


def test_truncated_and_corrupt_files(recorded, tmp_path):
    data = recorded.path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(TruncatedRecording) as err:
        _run(["log", "export", str(cut), "--npz", "-o", str(tmp_path / "x.npz")])
    assert "truncated" in _one_line(err) and "recover" in str(err.value)
    bad = bytearray(data)
    middle = _chunk_middle(recorded.path)
    bad[middle:middle + 64] = bytes(64)  # zeros over the middle of a chunk (its CRC'd records)
    corrupt = tmp_path / "corrupt.mcap"
    corrupt.write_bytes(bytes(bad))
    with pytest.raises((CorruptRecording, TruncatedRecording)) as err:
        info(corrupt)
    _one_line(err)


def test_unknown_schema_version(tmp_path):
    path = _tiny(tmp_path / "v2.mcap", version_line=f"# {JointTick.NAME}, schema version 2\n")
    with pytest.raises(UnknownSchemaVersion) as err:
        info(path)
    assert "schema version 2" in _one_line(err) and JointTick.NAME in str(err.value)
    meta = {"recording": {"recording_version": "99", "robot_id": "hoap2"}}
    with pytest.raises(UnknownSchemaVersion, match="layout version '99'"):
        info(_tiny(tmp_path / "layout.mcap", metadata=meta))


def test_another_robot_model_is_refused_for_export(tmp_path):
    path = _tiny(tmp_path / "other.mcap")  # its urdf_sha256 is not this URDF's
    with pytest.raises(ModelMismatch) as err:
        _run(["log", "export", str(path), "--npz", "-o", str(tmp_path / "o.npz")])
    assert "another robot model" in _one_line(err)
    assert len(load_arrays(path, check_urdf=False)["joints.seq"]) == 20


def test_info_reports_a_dropped_sequence_number(tmp_path, capsys):
    path = _tiny(tmp_path / "gap.mcap", skip_at=7)
    out = info(path)
    (joints,) = out["channels"]
    assert joints["count"] == 19
    assert joints["gaps"] == [{"after": 6, "missing": 3, "at_s": pytest.approx(0.008)}]
    assert _run(["log", "info", str(path)]) == 0
    assert "3 missing after sequence 6" in capsys.readouterr().out


def test_ticks_the_ring_had_no_room_for_are_counted_and_show_as_gaps(tmp_path, model,
                                                                     mock_ticks):
    """A tiny ring filled faster than the child drains it: the control thread never
    waits, it drops; the file shows exactly the dropped ticks as gaps."""
    path = tmp_path / "drops.mcap"
    rec = Recorder(path, model, RecorderConfig(mode="process", ring_ticks=4, tf_rate=0))
    ticks = mock_ticks(400)
    with rec:
        for frame, cmd, applied in ticks:
            rec.tick(frame, cmd, applied)
    stats = rec.close()
    assert stats["dropped_ticks"] > 0
    out = info(path)
    by_topic = {c["topic"]: c for c in out["channels"]}
    for topic in ch.TICK_TOPICS:
        c = by_topic[topic]
        assert c["count"] + c["missing"] <= 400
        # the recorder knows a drop only from the next tick it gets: a run of drops at
        # the very end has no later tick to show it
        assert c["missing"] == stats["lost_ticks"]
        assert c["count"] == 400 - stats["dropped_ticks"]
    assert stats["lost_ticks"] <= stats["dropped_ticks"]


@pytest.mark.parametrize("mode", ["process", "feeder"])
def test_a_lockstepped_loop_that_waits_for_the_writer_drops_nothing(tmp_path, model,
                                                                    mock_ticks, mode):
    """The same tiny ring, but the loop (lock-stepped: it has no deadline) waits while the
    writer's backlog fills half of it: every tick is in the file."""
    path = tmp_path / "waited.mcap"
    rec = Recorder(path, model, RecorderConfig(mode=mode, ring_ticks=4, tf_rate=0))
    with rec:
        for frame, cmd, applied in mock_ticks(400):
            rec.tick(frame, cmd, applied)
            assert rec.wait_for_writer()
            assert rec.backlog <= 2
    stats = rec.close()
    _assert_every_tick(path, stats, 400)


def test_the_tap_on_a_lockstepped_backend_waits_instead_of_dropping(tmp_path):
    """A recording of a lock-stepped backend (the mock) through the tap, on the tiny ring:
    the tap waits for the writer after each tick, so no tick drops; the backend knows it
    may (DART paced to the wall clock does not)."""
    backend = make_backend("mock")
    assert lock_stepped(backend)
    assert lock_stepped(make_backend("dart")) and not lock_stepped(
        make_backend("dart", realtime=True))
    path = tmp_path / "tapped.mcap"
    backend.configure()
    backend.activate()
    try:
        config = RecorderConfig(mode="process", ring_ticks=4, tf_rate=0)
        with recording(path, backend, config=config) as tap:
            loop = TickLoop(backend, [tap])
            hold = backend.hold_command()
            for _ in range(400):
                loop.tick(lambda frame: hold)
        stats = tap.recorder.stats
    finally:
        backend.close()
    _assert_every_tick(path, stats, 400)


def _assert_every_tick(path, stats: dict, n: int) -> None:
    assert stats["dropped_ticks"] == 0 and stats["lost_ticks"] == 0, stats
    by_topic = {c["topic"]: c for c in info(path)["channels"]}
    for topic in ch.TICK_TOPICS:
        assert by_topic[topic]["count"] == n and by_topic[topic]["missing"] == 0


def test_recover_refuses_to_overwrite_its_input(recorded, tmp_path):
    copy = tmp_path / "copy.mcap"
    shutil.copy(recorded.path, copy)
    with pytest.raises(HoapError, match="not over its input"):
        _run(["log", "recover", str(copy), "-o", str(copy)])


def test_log_without_an_action_is_a_usage_error():
    with pytest.raises(HoapError, match="give an action"):
        _run(["log"])
    assert isinstance(_Parser(prog="x"), argparse.ArgumentParser)


def test_an_unwritable_file_fails_at_start_in_one_line(tmp_path, model):
    rec = Recorder(tmp_path / "no" / "such" / "dir.mcap", model)
    with pytest.raises(HoapError) as err:
        rec.start()
    assert "cannot write" in _one_line(err)
    assert rec._proc.poll() is not None  # the child is gone
