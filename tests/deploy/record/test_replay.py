"""``hoapstack replay --mode controller``: a fresh controller on a recording's inputs gives
the recorded outputs exactly, for a ``sim --record`` run and a lock-stepped deploy run."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hoapstack.deploy.record.logs.export import load_arrays
from hoapstack.deploy.record.replay import controller as replay_mod
from hoapstack.deploy.record.replay.controller import NotReplayable, replay_controller
from hoapstack.deploy.record.tap import recording
from hoapstack.paths import description_hash
from hoapstack.runtime.controllers import ControllerOptions
from hoapstack.runtime.stance import run_stance

ROOT = Path(__file__).resolve().parents[3]
LEARNED = ROOT / "examples" / "learned.npz"

pytestmark = pytest.mark.timeout(180)


@pytest.fixture(scope="module")
def sim_recording(tmp_path_factory) -> tuple[Path, dict]:
    """hoapstack sim --controller wholebody --com-ref step (1.5 s, DART lockstep), recorded."""
    path = tmp_path_factory.mktemp("replay") / "sim.mcap"
    out = run_stance("dart", {}, "wholebody",
                     ControllerOptions(duration=1.5, com_ref="step:0.005:0.3"),
                     record=lambda robot, law: recording(path, robot, law.controller))
    return path, out


def test_sim_recording_replays_to_zero(sim_recording):
    path, out = sim_recording
    assert out["fell"] is False
    got = replay_controller(path)
    assert got["ticks"] == out["ticks"] == 1500
    assert got["max_divergence"] == 0.0 and got["first_divergent_tick"] is None
    a = load_arrays(path)
    # the robot stood on what was replayed: ZMP inside the polygon, references recorded
    assert a["control.zmp_margin"][10:].min() > 0.005
    assert (a["control.ref_mode"][1:] == 1).all()  # position mode after the first tick
    assert np.ptp(a["control.ref_position"][1:, 0]) > 0.003  # the step is in the inputs


def test_sim_mode_plays_the_targets_back_into_dart(sim_recording, tmp_path):
    """Open loop from the run's start: the same simulation gives the same joints."""
    from hoapstack.deploy.record.replay.sim import replay_sim

    path, _ = sim_recording
    out = replay_sim(path, tmp_path / "sim.png")
    assert out["ticks"] == 1500 and out["error"] is None
    assert out["max_rad"] == 0.0 and out["per_joint"]["r_knee"]["rms_rad"] == 0.0
    assert (tmp_path / "sim.png").read_bytes()[:4] == b"\x89PNG"
    # another robot under the same targets: the difference shows, joint by joint
    other = replay_sim(path, backend_options={"plant_error": "body_com_x_plus_1cm"})
    assert other["max_rad"] > 1e-4 and other["rms_rad"] > 0


def test_replay_detects_another_controller(sim_recording, monkeypatch):
    """The comparison can fail: the same inputs through other gains diverge at once."""
    path, _ = sim_recording
    real = replay_mod.controller_config
    monkeypatch.setattr(replay_mod, "controller_config",
                        lambda meta: dataclasses.replace(real(meta), zmp_gain=0.06))
    got = replay_controller(path)
    assert got["max_divergence"] > 1e-9 and got["first_divergent_tick"] is not None


def test_a_recording_without_the_controller_is_refused(recorded):
    """The shared fixture's file has no controller configuration: one-line error."""
    with pytest.raises(NotReplayable, match="no controller configuration"):
        replay_controller(recorded.path)


@pytest.mark.skipif(not LEARNED.is_file(), reason="no examples/learned.npz")
def test_deploy_lockstep_records_and_replays_to_zero(tmp_path):
    path = tmp_path / "deploy.mcap"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p))
    cli = [sys.executable, "-m", "hoapstack.cli"]
    run = subprocess.run([*cli, "deploy", "--json", "--policy", str(LEARNED), "--backend",
                          "dart", "--clock", "lockstep", "--duration", "1.0", "--record",
                          str(path)], env=env, capture_output=True, text=True, timeout=150,
                         stdin=subprocess.DEVNULL)
    assert run.returncode == 0, run.stderr[-2000:]
    out = json.loads(run.stdout.strip().splitlines()[-1])
    assert out["recording"] == str(path) and out["fell"] is False
    rep = subprocess.run([*cli, "replay", str(path), "--mode", "controller", "--json"],
                         env=env, capture_output=True, text=True, timeout=120)
    assert rep.returncode == 0, rep.stderr[-2000:]
    got = json.loads(rep.stdout)
    assert got["max_divergence"] == 0.0
    a = load_arrays(path)
    controlled = a["control.controlled"]
    # task (1 s) and the controlled stop (0.5 s) ran the controller; the frozen targets not
    assert got["ticks"] == int((controlled > 0).sum()) == 1500
    assert controlled[0] == 2 and controlled[-1] == 0
    assert a["control.zmp_margin"][controlled > 0][10:].min() > 0.005  # it stood
    # what the node published and received is in the file: the state at 100 Hz of robot
    # clock, every command the policy sent (one per 50 ms decision) with its receipt
    assert len(a["state.seq"]) >= 100 and np.all(np.diff(a["state.seq"]) == 1)
    n_cmd = out["commands_received"]
    assert n_cmd >= 10 and len(a["cmd/com_velocity.seq"]) == n_cmd
    receipt = a["cmd/com_velocity/receipt.age"]
    assert len(receipt) == n_cmd and (receipt >= 0).all() and np.isfinite(receipt).all()
    # every command gets in within a few ticks of robot time (lock-stepped: the task clock is
    # the robot's), the last one too, which answers a decision the loop does not wait for:
    # before the loop gave the GIL away each tick, its callback waited 65-390 ms of robot time
    late = a["cmd/com_velocity/receipt.received"] - a["cmd/com_velocity.observed_t"]
    assert late.max() < 0.03, late
    assert any("phase stop" in e for e in a["events.text"])


@pytest.mark.skipif(not LEARNED.is_file(), reason="no examples/learned.npz")
def test_deploy_no_ball_records_and_replays_to_zero(tmp_path):
    """The no-ball task (RobotSequence: ramp, settle, take-over, task, stop) on DART."""
    path = tmp_path / "noball.mcap"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p))
    cli = [sys.executable, "-m", "hoapstack.cli"]
    run = subprocess.run([*cli, "deploy", "--json", "--policy", str(LEARNED), "--backend",
                          "dart", "--task", "no-ball", "--clock", "lockstep", "--ramp", "0.5",
                          "--duration", "1.0", "--record", str(path)], env=env,
                         capture_output=True, text=True, timeout=150, stdin=subprocess.DEVNULL)
    assert run.returncode == 0, run.stderr[-2000:]
    out = json.loads(run.stdout.strip().splitlines()[-1])
    assert out["recording"] == str(path) and out["fell"] is False and out["task"] == "no-ball"
    got = replay_controller(path)
    assert got["max_divergence"] == 0.0 and got["start"] == "take_over", got
    a = load_arrays(path)
    controlled = a["control.controlled"]
    # the ramp and settle (0.5 + 0.5 s) before the take-over, the frozen targets after
    first = int(np.flatnonzero(controlled)[0])
    assert controlled[first] == 3 and not controlled[:first].any() and controlled[-1] == 0
    assert first >= 1000 and got["ticks"] == int((controlled > 0).sum()) >= 1500
    assert len(a["cmd/com_velocity.seq"]) == out["commands_received"] >= 10
    # the policy file the run used, by its hash (the robot node read its task from it)
    rec = json.loads(str(a["metadata"]))["recording"]
    assert rec["policy_sha256"] == description_hash(LEARNED) and rec["policy_file"] == str(LEARNED)


@pytest.mark.parametrize("speed", [None, 4.0])
def test_republish_puts_every_message_at_the_recorded_timing(sim_recording, speed):
    """A second session on loopback counts every message of every channel, in order."""
    import threading
    from collections import Counter

    from hoapstack.deploy.bus import Bus, make_config
    from hoapstack.deploy.nodes.launch import free_port
    from hoapstack.deploy.record.logs.info import info
    from hoapstack.deploy.record.replay.republish import republish

    path, _ = sim_recording
    expected = {c["topic"]: c["count"] for c in info(path)["channels"]
                if c["schema"].startswith("hoapstack_msgs/")}
    ep = f"tcp/127.0.0.1:{free_port()}"
    got: Counter = Counter()
    last_seq: dict[str, int] = {}
    in_order = [True]
    lock = threading.Lock()

    def on_sample(sample) -> None:
        topic = "/" + str(sample.key_expr).split("/replay/", 1)[1]
        # the header's seq: after the encapsulation (4 bytes), the robot id string (uint32
        # length, "hoap2\0") and padding to 8 within the CDR body: bytes 20..28
        seq = int.from_bytes(bytes(sample.payload)[20:28], "little")
        with lock:
            got[topic] += 1
            if topic in last_seq and seq <= last_seq[topic]:
                in_order[0] = False
            last_seq[topic] = seq

    with Bus(make_config(listen=[ep]), "hoap2") as sub_bus:
        sub = sub_bus.session.declare_subscriber("hoapstack/hoap2/replay/**", on_sample)
        with Bus(make_config(listen=[], connect=[ep]), "hoap2") as pub_bus:
            import time
            time.sleep(0.5)  # the sessions meet
            out = republish(path, pub_bus, speed)
            deadline = time.monotonic() + 10
            while sum(got.values()) < out["published"] and time.monotonic() < deadline:
                time.sleep(0.05)
        sub.undeclare()
    assert dict(got) == expected == out["per_topic"] and in_order[0]
    if speed is not None:  # 1.5 s recorded at x4: ~0.37 s of wall clock, never less
        assert out["wall_seconds"] >= out["recorded_seconds"] / speed - 1e-3


@pytest.mark.skipif(not LEARNED.is_file(), reason="no examples/learned.npz")
def test_eval_record_episode_replays_to_zero(tmp_path):
    """eval --record: the learned episode, recorded in this process, punches and replays."""
    from hoapstack.deploy.record.episodes import record_episodes
    from hoapstack.learning.evaluate import learned_task

    policy, spec = learned_task(LEARNED)
    (ep,) = record_episodes(tmp_path, policy, spec, runs=1, spread=0.0, policy_file=LEARNED)
    assert ep["fell"] is False and ep["momentum"] > 0.03  # the ball was punched
    got = replay_controller(ep["file"])
    assert got["max_divergence"] == 0.0 and got["ticks"] == 1900
    rec = json.loads(str(load_arrays(ep["file"])["metadata"]))["recording"]
    assert rec["policy_sha256"] == description_hash(LEARNED)
