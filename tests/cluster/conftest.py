"""A real Ray cluster of two nodes on this host, stopped (every process of it) whatever happens.

Each node reserves one CPU. The cluster lives in its own temporary folder and authenticates
with a fresh random token (one per test session); the cleanup kills exactly the processes
whose command line names that folder, and their children (``ray stop`` would stop every Ray
cluster on the machine).
Ray's servers listen on every interface whatever ``--node-ip-address`` says (Ray replaces a
loopback address by the host's); the clients here connect over 127.0.0.1 and the token keeps
others out.
"""

from __future__ import annotations

import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
RAY = str(Path(sys.executable).with_name("ray"))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def _ppid(pid: int) -> int:
    try:
        return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
    except (OSError, IndexError, ValueError):
        return -1


def cluster_pids(folder: Path) -> set[int]:
    """Processes whose command line names ``folder``, and all their descendants."""
    pids = [int(p.name) for p in Path("/proc").iterdir() if p.name.isdigit()]
    mine = {p for p in pids if str(folder) in _cmdline(p)}
    grew = True
    while grew:
        more = {p for p in pids if _ppid(p) in mine} - mine
        mine |= more
        grew = bool(more)
    return mine - {os.getpid()}


def raylet_pid(folder: Path, node_manager_port: int) -> int:
    for pid in cluster_pids(folder):
        line = _cmdline(pid)
        if "raylet/raylet" in line and f"--node_manager_port={node_manager_port}" in line:
            return pid
    raise AssertionError(f"no raylet with node manager port {node_manager_port}")


@dataclass
class Cluster:
    address: str
    folder: Path
    env: dict
    second_raylet: int


def _start(args: list[str], env: dict) -> None:
    out = subprocess.run([RAY, "start", *args], env=env, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]


@pytest.fixture(scope="session")
def ray_token():
    """One token file for the session's clusters (Ray keeps the first token it loads for
    the life of the process, so every cluster this test process joins shares it)."""
    folder = Path(tempfile.mkdtemp(prefix="hsraytok"))
    token = folder / "token"
    token.write_text(secrets.token_hex(32))
    yield token
    shutil.rmtree(folder, ignore_errors=True)


@pytest.fixture
def ray_cluster(monkeypatch, ray_token):
    folder = Path(tempfile.mkdtemp(prefix="hsray", dir="/tmp"))  # short: socket path limits
    token = ray_token
    env = dict(os.environ, RAY_AUTH_TOKEN_PATH=str(token), RAY_USAGE_STATS_ENABLED="0",
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
               # a lost node is noticed within ~2 s instead of ~15 s
               RAY_health_check_period_ms="500", RAY_health_check_failure_threshold="3",
               RAY_health_check_timeout_ms="1000")
    port, nm_port = free_port(), free_port()
    common = ["--num-cpus=1", "--node-ip-address=127.0.0.1", f"--temp-dir={folder}"]
    try:
        _start(["--head", f"--port={port}", "--include-dashboard=false",
                f"--dashboard-port={free_port()}",
                "--disable-usage-stats", *common], env)
        _start([f"--address=127.0.0.1:{port}", f"--node-manager-port={nm_port}", *common], env)
        for key in ("RAY_AUTH_TOKEN_PATH", "RAY_USAGE_STATS_ENABLED"):
            monkeypatch.setenv(key, env[key])
        monkeypatch.delenv("RAY_ADDRESS", raising=False)
        yield Cluster(f"127.0.0.1:{port}", folder, env, raylet_pid(folder, nm_port))
    finally:
        try:
            import ray
            ray.shutdown()
        except ImportError:
            pass
        for _ in range(3):
            pids = cluster_pids(folder)
            for pid in pids:
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
            if not pids:
                break
            time.sleep(0.5)
        assert not cluster_pids(folder), "Ray processes survived the cleanup"
        shutil.rmtree(folder, ignore_errors=True)
