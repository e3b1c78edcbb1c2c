"""The executors a run can use, by name, and the checks made before one starts.

``local`` is :class:`~hoapstack.learning.rollout.RolloutPool` (spawned processes on this
machine, the default: nothing else starts, Ray is not imported). ``ray`` runs the
episodes on actors of a Ray cluster (:mod:`.ray_pool`); Ray is imported only then.
Both give the same episodes for the same jobs, so the learner's result depends only
on the run's seed and worker count.
"""

from __future__ import annotations

import os
import socket
from dataclasses import dataclass
from urllib.parse import urlsplit

from hoapstack.exceptions import HoapError
from hoapstack.learning.rollout import EnvSpec, Executor, PoolFactory, local_pool

EXECUTORS = ("local", "ray")
INSTALL_HINT = 'pip install "hoapstack[cluster]"'


class ExecutorError(HoapError):
    """An executor that cannot run here (Ray missing, its cluster unreachable)."""


class MissingExtra(ExecutorError):
    """The optional dependency of an executor is not installed (a usage error)."""


@dataclass(frozen=True, slots=True)
class ExecutorChoice:
    """Which executor runs the episodes, and where.

    Attributes:
        name: "local" or "ray".
        address: the Ray cluster: "auto" (the one this machine belongs to, or
            ``RAY_ADDRESS``), ``HOST:PORT`` of a head's GCS, or ``ray://HOST:PORT``
            (Ray Client); None: "auto".
        cpus_per_worker: CPUs a Ray rollout actor reserves (one DART world uses one core).
    """

    name: str = "local"
    address: str | None = None
    cpus_per_worker: float = 1.0

    def __post_init__(self):
        if self.name not in EXECUTORS:
            raise ExecutorError(f"unknown executor {self.name!r}; valid: {', '.join(EXECUTORS)}")
        if self.cpus_per_worker <= 0:
            raise ExecutorError(f"cpus per worker must be > 0, got {self.cpus_per_worker}")

    def check(self) -> None:
        """Fail now, in one line, if this executor cannot run (before anything is written).

        Raises:
            MissingExtra: ``ray`` chosen and Ray not importable.
            ExecutorError: the Ray address is malformed or nothing listens there.
        """
        if self.name == "local":
            return
        try:
            import ray  # noqa: F401  (the import is the check; the ray executor imports it anyway)
        except ImportError:
            raise MissingExtra(f"--executor ray needs Ray, which is not installed: "
                               f"{INSTALL_HINT}") from None
        address = self.address or os.environ.get("RAY_ADDRESS") or "auto"
        if address != "auto":
            reachable(address)

    def factory(self) -> PoolFactory:
        """The pool factory of this executor (``local_pool`` or a Ray pool's; for Ray this
        process joins the cluster here and stays joined until it exits)."""
        if self.name == "local":
            return local_pool
        self.check()
        from hoapstack.cluster.ray_pool import RayPool, connect  # imports ray: only now

        try:  # join the cluster now, before the command writes anything
            connect(self.address)
        except Exception as err:  # ray.init: ConnectionError, AuthenticationError, ...
            first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            raise ExecutorError(f"cannot join the Ray cluster at {self.address or 'auto'}: "
                                f"{first}") from None

        def ray_pool(spec: EnvSpec, workers: int) -> Executor:
            return RayPool(spec, workers, self.address, self.cpus_per_worker)

        return ray_pool


def reachable(address: str, timeout: float = 3.0) -> None:
    """Raise :class:`ExecutorError` unless something accepts TCP at ``address``.

    ``HOST:PORT`` or ``ray://HOST:PORT``; Ray's own connect waits a minute or more on
    an address where nothing listens, so this answers first.
    """
    parts = urlsplit(address if "://" in address else f"gcs://{address}")
    try:
        host, port = parts.hostname, parts.port
    except ValueError:
        host, port = None, None
    if parts.scheme not in ("gcs", "ray") or not host or port is None:
        raise ExecutorError(f"Ray address {address!r} is not auto, HOST:PORT or ray://HOST:PORT")
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except OSError as err:
        raise ExecutorError(f"Ray address {address} is unreachable ({err.strerror or err}); "
                            f"is a head running there (ray start --head)?") from None
