"""The policy modes that replay the nominal run: com-trajectory and joint-trajectory.

The robot node runs as its own process (DART, lock-stepped); the policy node too, or this
test serves a trajectory itself (a bad one). Every process is killed at teardown.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hoapstack.deploy.bus import Bus, make_config
from hoapstack.deploy.messages import RobotState
from hoapstack.deploy.nodes.launch import free_port
from hoapstack.deploy.trajectory import (
    TrajectoryRefused,
    assemble,
    check_trajectory,
    chunks,
    trajectory_key,
)
from hoapstack.learning.export import (
    MalformedLearnedFile,
    decision_commands,
    load_learned,
    save_learned,
)

ROOT = Path(__file__).resolve().parents[2]
LEARNED = ROOT / "examples" / "learned.npz"

pytestmark = [pytest.mark.timeout(120), pytest.mark.skipif(not LEARNED.is_file(),
                                                           reason="no examples/learned.npz")]


@pytest.fixture(scope="module")
def nominal():
    """The learned policy's nominal run re-run now (eval's: start offset 0), the commands of
    its ticks, and the shipped file."""
    from hoapstack.learning.evaluate import nominal_run

    ep, commands = nominal_run(LEARNED)
    return ep, load_learned(LEARNED), commands


@pytest.fixture(scope="module")
def without_commands(tmp_path_factory) -> Path:
    """examples/learned.npz as files were before the nominal command column."""
    path = tmp_path_factory.mktemp("learned") / "old.npz"
    with np.load(LEARNED, allow_pickle=False) as z:
        np.savez(path, **{k: z[k] for k in z.files if k != "nominal_command"})
    return path


@pytest.fixture
def procs(reap):
    started: list[subprocess.Popen] = []

    def start(argv: list[str]) -> subprocess.Popen:
        started.append(subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                        stderr=subprocess.PIPE, text=True))
        return started[-1]

    try:
        yield start
    finally:
        reap(started)


def summary(proc: subprocess.Popen, timeout: float = 90.0) -> tuple[dict, str]:
    out, err = proc.communicate(timeout=timeout)
    lines = [ln for ln in out.splitlines() if ln.startswith("{")]
    assert lines, f"no summary; exit {proc.returncode}; stderr: {err[-800:]}"
    return json.loads(lines[-1]), err


def robot(procs, ep: str, policy: Path = LEARNED) -> subprocess.Popen:
    return procs([sys.executable, "-m", "hoapstack.cli", "deploy", "--role", "robot", "--json",
                  "--policy", str(policy), "--backend", "dart", "--clock", "lockstep",
                  "--listen", ep])


def policy(procs, ep: str, mode: str, path: Path = LEARNED) -> subprocess.Popen:
    # Through launch.run_policy: a wall-clock duration bounds it (the CLI's policy node runs
    # until a signal).
    code = ("import json, sys; from pathlib import Path; from hoapstack.deploy.nodes.launch "
            "import BusOptions, DeployPlan, run_policy; print(json.dumps(run_policy(DeployPlan("
            f"Path({str(path)!r}), mode={mode!r}, bus=BusOptions(listen=(), "
            f"connect=({ep!r},))), duration=90)))")
    return procs([sys.executable, "-c", code])


# -- the command column ------------------------------------------------------------------
def test_the_shipped_file_holds_the_nominal_runs_commands(nominal):
    ep, L, exact = nominal
    # the same run up to round-off: a controller change that only reorders a sum moves the
    # last bit (the behaviour reference's tolerance is 1e-9; the commands agree to 1e-16)
    assert L.nominal_command is not None
    np.testing.assert_allclose(L.nominal_command, exact, rtol=0, atol=1e-12)
    assert np.array_equal(exact[500:1900:50], np.clip(ep.a, -0.2, 0.2))  # what eval applied
    assert np.all(exact[:500] == 0) and len(exact) == len(L.nominal_t)
    assert np.abs(ep.info["trace"]["com"] - L.nominal_com).max() < 1e-9  # the recorded run


def test_old_files_without_the_column_still_load(nominal, without_commands):
    _, _, exact = nominal
    old = load_learned(without_commands)
    assert old.nominal_command is None
    # an old file's commands, rebuilt from the recorded true CoM, are within 2e-5 m/s
    rebuilt = decision_commands(old.policy(), old.nominal_com[:, 0], old.task)
    assert np.abs(rebuilt - exact).max() < 2e-5


def test_set_optional_adds_the_column_and_keeps_every_other_array(nominal, without_commands,
                                                                  tmp_path):
    import shutil

    from hoapstack.learning.export import LearnedFileError, set_optional

    _, _, exact = nominal
    path = shutil.copy(without_commands, tmp_path / "learned.npz")
    with np.load(path) as z:
        before = {k: z[k] for k in z.files}
    set_optional(path, "nominal_command", exact)
    with np.load(path) as z, np.load(LEARNED) as shipped:
        assert sorted(z.files) == sorted([*before, "nominal_command"]) == sorted(shipped.files)
        for k, a in before.items():
            assert z[k].dtype == a.dtype and z[k].tobytes() == a.tobytes(), k
            assert shipped[k].tobytes() == a.tobytes(), k
        np.testing.assert_allclose(z["nominal_command"], shipped["nominal_command"],
                                   rtol=0, atol=1e-12)  # the same run, up to round-off
    written = Path(path).read_bytes()
    with pytest.raises(MalformedLearnedFile, match="nominal_command has shape"):
        set_optional(path, "nominal_command", exact[:-1])
    with pytest.raises(LearnedFileError, match="not an optional column"):
        set_optional(path, "theta", np.zeros(100))
    assert Path(path).read_bytes() == written and not list(tmp_path.glob("*.tmp"))


def test_a_command_column_of_the_wrong_length_is_refused(nominal, tmp_path):
    _, L, _ = nominal
    with pytest.raises(MalformedLearnedFile, match="nominal_command has shape"):
        save_learned(tmp_path / "bad.npz", L.policy(), nominal_t=L.nominal_t,
                     nominal_com=L.nominal_com, nominal_q=L.nominal_q,
                     nominal_q_target=L.nominal_q_target, joint_names=L.joint_names,
                     task=L.task, meta=L.meta, nominal_command=np.zeros(5))


# -- com-trajectory ------------------------------------------------------------------------
def test_com_trajectory_replays_the_nominal_commands_and_stands(procs, nominal):
    ep = f"tcp/127.0.0.1:{free_port()}"
    r = robot(procs, ep)
    p = policy(procs, ep, "com-trajectory")
    out, err = summary(r)
    p.kill()
    # Open loop, but the exact commands of a deterministic simulation: the nominal run again.
    assert out["fell"] is False and out["ended_held"] is True, (out, err[-600:])
    assert out["commands_received"] == 28 and out["stale_events"] == 0
    assert out["ball_momentum"] == pytest.approx(nominal[0].momentum, abs=1e-9)


# -- joint-trajectory ----------------------------------------------------------------------
def test_check_names_the_joint_and_the_tick():
    from hoapstack.model import Hoap2Model

    m = Hoap2Model()
    names = tuple(m.joint_names)
    q = np.tile((m.lower + m.upper) / 2, (300, 1))
    check_trajectory(q, names, m.lower, m.upper, m.velocity_limit)  # still: fine
    far = q.copy()
    far[120:, 4] = m.upper[4] + 0.1
    with pytest.raises(TrajectoryRefused, match=f"joint {names[4]!r} at tick 120 .* limits"):
        check_trajectory(far, names, m.lower, m.upper, m.velocity_limit)
    fast = q.copy()
    fast[200:, 7] += 0.5 * m.velocity_limit[7] * 0.001 * 3  # 1.5 x its speed in one tick
    with pytest.raises(TrajectoryRefused, match=f"joint {names[7]!r} at tick 200 moves"):
        check_trajectory(fast, names, m.lower, m.upper, m.velocity_limit)
    with pytest.raises(TrajectoryRefused, match="tick 0 is .* from where it stands"):
        check_trajectory(q, names, m.lower, m.upper, m.velocity_limit, start=q[0] + 0.2)
    back = assemble(chunks("hoap2", q)[::-1])  # chunks in any order
    assert np.array_equal(back, q)


def test_joint_trajectory_is_played_without_the_controller_and_stands(procs, nominal):
    ep = f"tcp/127.0.0.1:{free_port()}"
    r = robot(procs, ep)
    p = policy(procs, ep, "joint-trajectory")
    out, err = summary(r)
    p.kill()
    assert out["mode"] == "joint-trajectory" and out["trajectory_ticks"] == 1900, err[-600:]
    assert out["fell"] is False and out["ended_held"] is True and out["ticks"] == 2400
    assert out["commands_received"] == 0  # no CoM commands: the targets as recorded
    # Open loop, without the controller's feed-forward velocities: 1.7 % below on DART.
    assert out["ball_momentum"] == pytest.approx(nominal[0].momentum, rel=0.05)


def test_a_trajectory_beyond_a_joint_limit_is_refused_before_anything_moves(procs, nominal):
    _, L, _ = nominal
    q = np.array(L.nominal_q_target)
    q[812, 3] = 3.5  # rad: beyond any HOAP-2 joint's range
    ep = f"tcp/127.0.0.1:{free_port()}"
    r = robot(procs, ep)
    with Bus(make_config(listen=[], connect=[ep]), "hoap2") as bus:
        key = trajectory_key(bus.keys.prefix)
        data = [c.encode() for c in chunks("hoap2", q)]
        queryable = bus.session.declare_queryable(
            key, lambda query: [query.reply(key, d) for d in data])
        token = bus.token(bus.keys.alive_policy("bad"))
        states: list[RobotState] = []
        sub = bus.subscribe(bus.keys.state, RobotState, states.append)
        out, err = summary(r, 60)
        time.sleep(0.1)
        del queryable, token, sub
    assert out["trajectory_refused"] is not None, (out, err[-600:])
    assert f"joint {L.joint_names[3]!r} at tick 812" in out["trajectory_refused"]
    assert "nothing moved" in err
    assert out["ticks"] == 0 and states == []  # never activated, never published a state
