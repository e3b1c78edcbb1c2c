"""The ``learned.npz`` format: a learned CoM policy, ready to evaluate or deploy.

An uncompressed ``.npz`` (a zip of ``.npy`` arrays, each with a CRC-32) read with
``allow_pickle=False``: no Python objects, only numbers and strings.

======================  ============  =================================================
key                     shape         meaning
======================  ============  =================================================
format_version          ()            int, :data:`FORMAT_VERSION`
kind                    ()            str, :data:`KIND`
theta                   (n,)          policy weights, mu(x) = theta^T phi(x) [m/s]
sigma                   ()            exploration noise of the stochastic policy [m/s]
rbf_com_range           (2,)          RBF centre grid in CoM x [m]
rbf_t_range             (2,)          RBF centre grid in t [s]
rbf_shape               (2,)          centres per axis (n = product)
rbf_width_scale         ()            RBF width / grid spacing
table_com_x             (Nx,)         feedback table axis, CoM x [m], increasing
table_t                 (Nt,)         feedback table axis, t [s], increasing
table_mean              (Nx, Nt)      mu on the grid [m/s] (must match theta)
nominal_t               (N,)          time of the nominal run [s], 1 ms steps from 0
nominal_com             (N, 3)        CoM of the deterministic policy's run [m], world
nominal_q               (N, 21)       measured joint angles of that run [rad], canonical order
nominal_q_target        (N, 21)       joint targets sent in that run [rad], after the HAL clamps
nominal_command         (N,)          optional: CoM velocity command along psi applied at
                                      each tick of that run [m/s], 0 outside the decisions
joint_names             (21,)         str, the canonical joint order
task_json               ()            str, JSON of the task parameters
meta_json               ()            str, JSON of how it was made (algo, seed, ...)
description_hash        ()            str, SHA-256 (hex) of URDF + calibration bytes
======================  ============  =================================================

:func:`load_learned` checks every key, dtype, shape and finiteness, that the table
is the policy mean on its axes, and that the hash matches the robot description
in use; it raises a :class:`LearnedFileError` subclass naming the problem.

``nominal_command`` came later: a file without it still loads (``Learned.nominal_command``
is None) and a deployment reconstructs the commands with :func:`decision_commands`;
:func:`set_optional` adds it to an existing file without touching any other array.
"""

from __future__ import annotations

import json
import os
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hoapstack.constants import TICK
from hoapstack.exceptions import HoapError
from hoapstack.learning.features import FeatureError, RbfFeatures
from hoapstack.learning.policy import GaussianPolicy
from hoapstack.paths import default_calibration, default_urdf, description_hash

FORMAT_VERSION = 1
KIND = "hoapstack.learned"
N_JOINTS = 21


class LearnedFileError(HoapError):
    """A learned.npz that cannot be used. Attributes: path."""

    def __init__(self, path, message: str):
        self.path = str(path)
        super().__init__(f"{path}: {message}")


class CorruptLearnedFile(LearnedFileError):
    """Not a readable npz: truncated, bytes flipped, or not a zip at all."""


class MalformedLearnedFile(LearnedFileError):
    """Readable, but a key is missing or has the wrong type, shape or values."""


class LearnedVersionError(LearnedFileError):
    """A format version this code does not read."""


class DescriptionMismatch(LearnedFileError):
    """Learned on another URDF / calibration than the one in use."""


@dataclass(frozen=True, slots=True)
class Learned:
    """The validated contents of a learned.npz (arrays read-only)."""

    theta: np.ndarray
    sigma: float
    features: RbfFeatures
    table_com_x: np.ndarray
    table_t: np.ndarray
    table_mean: np.ndarray
    nominal_t: np.ndarray
    nominal_com: np.ndarray
    nominal_q: np.ndarray
    nominal_q_target: np.ndarray
    joint_names: tuple[str, ...]
    task: dict
    meta: dict
    description_hash: str
    nominal_command: np.ndarray | None = None

    def policy(self) -> GaussianPolicy:
        """The Gaussian policy; its ``mean`` is the deterministic feedback law."""
        return GaussianPolicy(self.features, self.sigma, theta=self.theta)


def current_description_hash() -> str:
    """SHA-256 of the URDF and calibration in use (see :mod:`hoapstack.paths`)."""
    return description_hash(default_urdf(), default_calibration())


def feedback_table(policy: GaussianPolicy, n_com: int = 41, n_t: int = 71,
                   margin: float = 0.25) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """mu on an even grid covering the RBF box plus ``margin`` of its size on each side."""
    f = policy.features
    lo, hi = f.com_range
    com = np.linspace(lo - margin * (hi - lo), hi + margin * (hi - lo), n_com)
    t = np.linspace(0.0, f.t_range[1] + margin * (f.t_range[1] - f.t_range[0]), n_t)
    grid = np.stack(np.meshgrid(com, t, indexing="ij"), axis=-1).reshape(-1, 2)
    return com, t, np.asarray(policy.mean(grid)).reshape(n_com, n_t)


def decision_commands(policy: GaussianPolicy, com_x, task: dict) -> np.ndarray:
    """The CoM velocity command [m/s] of each tick of a run, from its CoM x per tick.

    The punching task's law (:class:`hoapstack.learning.task.PunchEnv`): at each decision
    tick k (``t_start`` every ``decision_dt`` until ``t_end``) the command is mu(x, k * TICK),
    x the CoM x after tick k - 1 clipped to the observation box, clipped to ``v_max``, and it
    holds for the decision's ticks; 0 outside the window.

    Args:
        policy: the policy (its mean is used).
        com_x: (N,) CoM x [m] after each tick; the controller's estimate gives the run's
            exact commands, the true CoM an approximation.
        task: the learned file's task dict (``task["task"]`` holds the times).
    """
    com_x = np.asarray(com_x, dtype=float).reshape(-1)
    T = task["task"]
    first, every = round(T["t_start"] / TICK), round(T["decision_dt"] / TICK)
    end = min(round(T["t_end"] / TICK), com_x.size)
    out = np.zeros(com_x.size)
    for k in range(max(first, 1), end, every):
        x = float(np.clip(com_x[k - 1], -0.2, 0.2))  # the task's observation box
        a = float(np.asarray(policy.mean(np.array([x, k * TICK]))).reshape(-1)[0])
        out[k:min(k + every, end)] = min(max(a, -T["v_max"]), T["v_max"])
    return out


def save_learned(path, policy: GaussianPolicy, *, nominal_t, nominal_com, nominal_q,
                 nominal_q_target, joint_names, task: dict, meta: dict,
                 desc_hash: str | None = None, nominal_command=None) -> Path:
    """Write a learned.npz atomically (temporary file, then rename). Returns the path.

    ``nominal_command`` (N,) [m/s] is optional (see :func:`decision_commands`)."""
    path = Path(path)
    com, t, table = feedback_table(policy)
    arrays = {
        "format_version": np.array(FORMAT_VERSION, dtype=np.int64),
        "kind": np.array(KIND),
        "theta": np.asarray(policy.theta, dtype=float),
        "sigma": np.array(policy.sigma, dtype=float),
        **policy.features.params(),
        "table_com_x": com, "table_t": t, "table_mean": table,
        "nominal_t": np.asarray(nominal_t, dtype=float),
        "nominal_com": np.asarray(nominal_com, dtype=float),
        "nominal_q": np.asarray(nominal_q, dtype=float),
        "nominal_q_target": np.asarray(nominal_q_target, dtype=float),
        "joint_names": np.array(list(joint_names), dtype=str),
        "task_json": np.array(json.dumps(task, sort_keys=True)),
        "meta_json": np.array(json.dumps(meta, sort_keys=True)),
        "description_hash": np.array(desc_hash or current_description_hash()),
    }
    if nominal_command is not None:
        arrays["nominal_command"] = np.asarray(nominal_command, dtype=float)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as fh:
        np.savez(fh, **arrays)  # type: ignore[arg-type]  # numpy's stub: allow_pickle
    os.replace(tmp, path)
    load_learned(path, expected_hash=str(arrays["description_hash"]))  # never write garbage
    return path


# shape specs: ints are exact sizes, letters are sizes that must agree across keys
_SPEC = {
    "format_version": ("i", ()), "kind": ("U", ()), "theta": ("f", ("n",)), "sigma": ("f", ()),
    "rbf_com_range": ("f", (2,)), "rbf_t_range": ("f", (2,)), "rbf_shape": ("i", (2,)),
    "rbf_width_scale": ("f", ()), "table_com_x": ("f", ("X",)), "table_t": ("f", ("T",)),
    "table_mean": ("f", ("X", "T")), "nominal_t": ("f", ("N",)),
    "nominal_com": ("f", ("N", 3)), "nominal_q": ("f", ("N", N_JOINTS)),
    "nominal_q_target": ("f", ("N", N_JOINTS)),
    "joint_names": ("U", (N_JOINTS,)), "task_json": ("U", ()), "meta_json": ("U", ()),
    "description_hash": ("U", ()),
}
_OPTIONAL = {"nominal_command": ("f", ("N",))}  # later additions: absent in older files


def set_optional(path, key: str, values) -> Path:
    """Add (or replace) the optional column ``key`` of the learned file at ``path``.

    Every other array is written back as it was read (same dtype, same bytes); the new
    file goes to a temporary name, is validated, and only then replaces ``path``: a refused
    column leaves ``path`` as it was.

    Raises:
        LearnedFileError: ``path`` is no valid learned file, ``key`` is not an optional
            column, or ``values`` does not fit it (the subclass names the problem).
    """
    path = Path(path)
    if key not in _OPTIONAL:
        raise LearnedFileError(path, f"{key!r} is not an optional column (one of "
                                     f"{', '.join(_OPTIONAL)})")
    data = _read(path)
    expected = str(data["description_hash"]) if "description_hash" in data else None
    load_learned(path, expected_hash=expected)  # only a valid file is rewritten
    data[key] = np.asarray(values, dtype=float)
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "wb") as fh:
            np.savez(fh, **data)  # type: ignore[arg-type]  # numpy's stub: allow_pickle
        load_learned(tmp, expected_hash=expected)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    os.replace(tmp, path)
    return path


def _read(path: Path) -> dict[str, np.ndarray]:
    if not path.is_file():
        raise LearnedFileError(path, "no such file")
    with open(path, "rb") as fh:
        if fh.read(4) != b"PK\x03\x04":
            raise CorruptLearnedFile(path, "not an npz file (no zip signature); the file is "
                                           "truncated or damaged, or not a learned policy")
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}   # reading every member checks every CRC
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError, zlib.error) as err:
        raise CorruptLearnedFile(path, f"not a readable npz ({type(err).__name__}: {err}); "
                                       "the file is truncated or damaged") from err


def _check_shapes(path: Path, data: dict[str, np.ndarray]) -> None:
    sizes: dict[str, int] = {}
    optional = {k: v for k, v in _OPTIONAL.items() if k in data}
    for key, (kind, shape) in (_SPEC | optional).items():
        if key not in data:
            raise MalformedLearnedFile(path, f"missing key {key!r}")
        a = data[key]
        if a.dtype.kind != kind and not (kind == "f" and a.dtype.kind == "i"):
            raise MalformedLearnedFile(path, f"{key} has dtype {a.dtype}, expected kind {kind!r}")
        if len(a.shape) != len(shape):
            raise MalformedLearnedFile(path, f"{key} has shape {a.shape}, expected {shape}")
        for dim, want in zip(a.shape, shape, strict=True):
            want = sizes.setdefault(want, dim) if isinstance(want, str) else want
            if dim != want:
                want_shape = tuple(sizes.get(s, s) if isinstance(s, str) else s for s in shape)
                raise MalformedLearnedFile(path, f"{key} has shape {a.shape}, expected "
                                                 f"{want_shape}")
        if kind == "f" and not np.all(np.isfinite(a)):
            raise MalformedLearnedFile(path, f"{key} has non-finite values")


def load_learned(path, *, expected_hash: str | None = None, check_hash: bool = True) -> Learned:
    """Read and validate a learned.npz.

    Args:
        path: the file.
        expected_hash: description hash to require (default: that of the URDF and
            calibration in use).
        check_hash: set False to load a policy learned on another description.

    Raises:
        CorruptLearnedFile, MalformedLearnedFile, LearnedVersionError, DescriptionMismatch.
    """
    path = Path(path)
    data = _read(path)
    if "format_version" in data and data["format_version"].shape == ():
        version = data["format_version"]
        if version.dtype.kind != "i" or int(version) != FORMAT_VERSION:
            raise LearnedVersionError(path, f"format version {version} is not supported "
                                            f"(this hoapstack reads version {FORMAT_VERSION})")
    _check_shapes(path, data)
    if str(data["kind"]) != KIND:
        raise MalformedLearnedFile(path, f"kind is {str(data['kind'])!r}, expected {KIND!r}")
    try:
        features = RbfFeatures.from_params(data)
    except FeatureError as err:
        raise MalformedLearnedFile(path, f"bad RBF parameters: {err}") from err
    if data["theta"].shape != (features.size,):
        raise MalformedLearnedFile(path, f"theta has {data['theta'].size} weights, the RBF grid "
                                         f"{features.n_com} x {features.n_t} needs {features.size}")
    if not float(data["sigma"]) > 0:
        raise MalformedLearnedFile(path, f"sigma must be > 0, got {float(data['sigma'])}")
    for key in ("table_com_x", "table_t"):
        if data[key].size < 2 or np.any(np.diff(data[key]) <= 0):
            raise MalformedLearnedFile(path, f"{key} must be increasing with >= 2 entries")
    policy = GaussianPolicy(features, float(data["sigma"]), theta=data["theta"])
    grid = np.stack(np.meshgrid(data["table_com_x"], data["table_t"], indexing="ij"), axis=-1)
    table = np.asarray(policy.mean(grid.reshape(-1, 2))).reshape(data["table_mean"].shape)
    if not np.allclose(table, data["table_mean"], rtol=0, atol=1e-9):
        raise MalformedLearnedFile(path, "table_mean is not the policy mean on its axes")
    nt = data["nominal_t"]
    if nt.size and (abs(nt[0]) > 1e-9 or not np.allclose(np.diff(nt), TICK, atol=1e-9)):
        raise MalformedLearnedFile(path, f"nominal_t must start at 0 in {TICK} s steps")
    try:
        task, meta = json.loads(str(data["task_json"])), json.loads(str(data["meta_json"]))
    except json.JSONDecodeError as err:
        raise MalformedLearnedFile(path, f"task_json / meta_json is not JSON: {err}") from err
    got = str(data["description_hash"])
    if check_hash:
        want = expected_hash or current_description_hash()
        if got != want:
            raise DescriptionMismatch(path, f"learned on a robot description with hash "
                                            f"{got[:12]}..., the one in use has {want[:12]}...; "
                                            "retrain, or pass check_hash=False")
    return Learned(theta=_ro(data["theta"]), sigma=float(data["sigma"]), features=features,
                   table_com_x=_ro(data["table_com_x"]), table_t=_ro(data["table_t"]),
                   table_mean=_ro(data["table_mean"]), nominal_t=_ro(nt),
                   nominal_com=_ro(data["nominal_com"]), nominal_q=_ro(data["nominal_q"]),
                   nominal_q_target=_ro(data["nominal_q_target"]),
                   joint_names=tuple(str(n) for n in data["joint_names"]), task=task, meta=meta,
                   description_hash=got,
                   nominal_command=(_ro(data["nominal_command"]) if "nominal_command" in data
                                    else None))


def _ro(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a
