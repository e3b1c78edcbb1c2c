"""The Ray executor on a real two-node cluster: same learned.npz as the local pool, a node lost."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys

import numpy as np
import pytest
import ray

from hoapstack.cli import main
from hoapstack.cluster.executors import ExecutorChoice
from hoapstack.learning.report import finish
from hoapstack.learning.rollout import EnvSpec
from hoapstack.learning.task import TaskConfig
from hoapstack.learning.train import TrainConfig, Trainer
from hoapstack.wholebody.punch import PunchParams

SHORT = EnvSpec("punch", {"task": TaskConfig(t_start=0.3, t_end=1.2),
                          "punch": PunchParams(t_raise=0.1, raise_duration=0.6, t_a=0.9)})
CONFIG = TrainConfig(algo="cmaes", episodes=8, seed=3, workers=2, env=SHORT,
                     t_range=(0.3, 1.2), cma_popsize=4)


def _train_and_export(folder, pool) -> dict:
    tr = Trainer(CONFIG, folder / "run")
    tr.train(progress=False, pool=pool)
    finish(folder / "learned.npz", folder / "run", tr.deterministic_policy(), SHORT,
           [tr.history.returns], [tr.history.momentum], {"algo": "cmaes"}, workers=2,
           starts=(0.0,), pool=pool)
    with np.load(folder / "learned.npz", allow_pickle=False) as npz:
        return {k: npz[k] for k in npz.files}


def test_two_node_training_survives_a_lost_node_and_matches_the_local_pool(ray_cluster, tmp_path):
    """CMA-ES on two nodes, the second node's raylet killed mid-run: learned.npz bit for bit
    the local pool's, and the lost episode was re-run."""
    ray_pool_factory = ExecutorChoice("ray", ray_cluster.address).factory()
    pools = []

    def killing_pool(spec, workers):
        pool = ray_pool_factory(spec, workers)
        if not pools:  # the training's pool: its actors on both nodes, then lose the second
            placement = pool.placement()
            assert len({p["node_id"] for p in placement}) == 2, "the actors did not spread"
            head = ray.get_runtime_context().get_node_id()
            doomed = [ray_cluster.second_raylet,
                      *(p["pid"] for p in placement if p["node_id"] != head)]
            run = pool.run
            calls = []

            def run_then_kill(jobs):
                calls.append(1)
                if len(calls) == 2:  # the second generation: the second node dies with it
                    for pid in doomed:  # raylet and actor process, at once (a timer raced
                        os.kill(pid, signal.SIGKILL)  # fast episodes that ended first)
                return run(jobs)

            pool.run = run_then_kill
        pools.append(pool)
        return pool

    on_ray = _train_and_export(tmp_path / "ray", killing_pool)
    assert pools[0].lost >= 1 and pools[0].replaced >= 1 and pools[0].failed == 0
    local = _train_and_export(tmp_path / "local", ExecutorChoice("local").factory())
    assert on_ray.keys() == local.keys()
    for key in local:
        np.testing.assert_array_equal(on_ray[key], local[key], err_msg=key)


def test_a_missing_ray_is_a_usage_error_naming_the_extra(tmp_path, capsys, monkeypatch):
    """Without Ray importable, --executor ray exits 2 with the install line; nothing written."""
    monkeypatch.setitem(sys.modules, "ray", None)
    out = tmp_path / "x.npz"
    assert main(["train", "--executor", "ray", "--episodes", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and 'pip install "hoapstack[cluster]"' in err
    assert list(tmp_path.iterdir()) == []


def test_an_unreachable_ray_address_is_one_line_and_writes_nothing(tmp_path, capsys):
    """A Ray address where nothing listens: exit 1 at once, one line naming it, no files."""
    with socket.socket() as s:  # a port nothing listens on once closed
        s.bind(("127.0.0.1", 0))
        address = f"127.0.0.1:{s.getsockname()[1]}"
    for cmd in (["train", "--episodes", "1", "--out", str(tmp_path / "x.npz")],
                ["eval", "--policy", str(tmp_path / "x.npz")]):
        assert main([*cmd, "--executor", "ray", "--ray-address", address]) == 1
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and address in err and "unreachable" in err
    assert main(["train", "--executor", "ray", "--ray-address", "nonsense"]) == 1
    assert "'nonsense'" in capsys.readouterr().err
    # auto with no cluster on this host: Ray's own refusal, in one line
    assert main(["train", "--executor", "ray", "--out", str(tmp_path / "x.npz")]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "cannot join the Ray cluster at auto" in err
    assert list(tmp_path.iterdir()) == []


def test_the_local_default_does_not_import_ray():
    """Parsing, choosing the local executor and training on it leave Ray unimported."""
    code = ("import sys\n"
            "from hoapstack.cli import build_parser\n"
            "from hoapstack.cluster.executors import ExecutorChoice\n"
            "from hoapstack.learning.rollout import EnvSpec\n"
            "from hoapstack.learning.train import TrainConfig, Trainer\n"
            "import tempfile\n"
            "build_parser()\n"
            "cfg = TrainConfig(algo='cmaes', episodes=17, env=EnvSpec('pointmass'),"
            " t_range=(0.0, 1.0))\n"
            "Trainer(cfg, tempfile.mkdtemp()).train(progress=False,"
            " pool=ExecutorChoice().factory())\n"
            "assert 'ray' not in sys.modules, 'ray imported'\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, env=dict(os.environ, PYTHONPATH=os.getcwd()))
    assert out.returncode == 0, out.stderr[-2000:]


@pytest.fixture(autouse=True)
def _no_ray_address(monkeypatch):
    monkeypatch.delenv("RAY_ADDRESS", raising=False)


def test_actor_critic_on_ray_matches_the_local_pool_with_the_same_k(ray_cluster, tmp_path):
    """The actor-critic with K = 2 workers: the same learned parameters and history on Ray
    as on the local pool (K sets which episodes share a policy snapshot, not where they run)."""
    cfg = TrainConfig(algo="ac", episodes=12, seed=4, workers=2, env=EnvSpec("pointmass"),
                      t_range=(0.0, 1.0), alpha_actor=0.001)
    ray_pool = ExecutorChoice("ray", ray_cluster.address, cpus_per_worker=0.5).factory()
    on_ray = Trainer(cfg, tmp_path / "ray")
    on_ray.train(progress=False, pool=ray_pool)
    local = Trainer(cfg, tmp_path / "local")
    local.train(progress=False)
    np.testing.assert_array_equal(on_ray.policy.params, local.policy.params)
    assert on_ray.history.returns == local.history.returns
