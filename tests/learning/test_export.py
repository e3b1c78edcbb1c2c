"""Tests of the learned.npz format: round trip, and every kind of bad file rejected."""

import json
import zipfile

import numpy as np
import pytest

from hoapstack.learning import export as ex
from hoapstack.learning.features import RbfFeatures
from hoapstack.learning.policy import GaussianPolicy

N = 50


@pytest.fixture
def saved(tmp_path):
    rng = np.random.default_rng(0)
    pol = GaussianPolicy(RbfFeatures(com_range=(-0.03, 0.05)), sigma=0.015,
                         theta=rng.normal(0, 0.05, 100))
    names = [f"j{i}" for i in range(21)]
    path = ex.save_learned(tmp_path / "learned.npz", pol, nominal_t=np.arange(N) * 0.001,
                           nominal_com=rng.normal(size=(N, 3)), nominal_q=rng.normal(size=(N, 21)),
                           nominal_q_target=rng.normal(size=(N, 21)),
                           joint_names=names, task={"psi": np.pi / 3, "t_end": 3.0},
                           meta={"algo": "cmaes", "seed": 1})
    return path, pol


def _rewrite(path, **changes):
    with np.load(path, allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    for k, v in changes.items():
        if v is None:
            del data[k]
        else:
            data[k] = v
    np.savez(path, **data)


def test_round_trip_gives_back_the_same_policy(saved):
    """Saved and loaded policy, table, trajectories, task and hash agree with what was saved."""
    path, pol = saved
    got = ex.load_learned(path)
    np.testing.assert_array_equal(got.theta, pol.theta)
    assert got.sigma == pytest.approx(0.015)
    assert got.features.com_range == (-0.03, 0.05)
    x = np.array([[0.01, 2.2], [-0.02, 0.7]])
    np.testing.assert_allclose(got.policy().mean(x), pol.mean(x))
    assert got.table_mean.shape == (got.table_com_x.size, got.table_t.size)
    assert got.nominal_q.shape == (N, 21) and got.joint_names[3] == "j3"
    assert got.task["t_end"] == 3.0 and got.meta["algo"] == "cmaes"
    assert got.description_hash == ex.current_description_hash()
    assert not got.theta.flags.writeable


def test_truncated_file_is_rejected(saved):
    """A file cut short raises CorruptLearnedFile."""
    path, _ = saved
    blob = path.read_bytes()
    for cut in (len(blob) // 2, len(blob) - 10, 10):
        path.write_bytes(blob[:cut])
        with pytest.raises(ex.CorruptLearnedFile, match="truncated or damaged"):
            ex.load_learned(path)


def test_flipped_bytes_are_rejected(saved):
    """Flipping bytes anywhere in the file raises a LearnedFileError, never loads."""
    path, _ = saved
    blob = bytearray(path.read_bytes())
    rng = np.random.default_rng(1)
    for pos in rng.integers(0, len(blob), 40):
        bad = bytearray(blob)
        bad[pos] ^= 0xFF
        path.write_bytes(bytes(bad))
        with pytest.raises(ex.LearnedFileError):
            ex.load_learned(path)


def test_missing_key_is_rejected(saved):
    """A missing array is named in a MalformedLearnedFile."""
    path, _ = saved
    _rewrite(path, nominal_q=None)
    with pytest.raises(ex.MalformedLearnedFile, match="missing key 'nominal_q'"):
        ex.load_learned(path)


@pytest.mark.parametrize("key,value,match", [
    ("theta", np.zeros(99), "theta has 99 weights"),
    ("nominal_com", np.zeros((N, 2)), "nominal_com has shape"),
    ("nominal_q", np.zeros((N + 1, 21)), "nominal_q has shape"),
    ("nominal_q_target", np.zeros((N, 20)), "nominal_q_target has shape"),
    ("table_mean", np.zeros((3, 3)), "table_mean has shape"),
    ("theta", np.full(100, np.nan), "non-finite"),
    ("joint_names", np.zeros(21), "dtype"),
    ("table_mean", None, "missing"),
])
def test_wrong_shapes_and_types_are_rejected(saved, key, value, match):
    """Wrong shapes, dtypes and non-finite values raise MalformedLearnedFile naming the key."""
    path, _ = saved
    _rewrite(path, **{key: value})
    with pytest.raises(ex.MalformedLearnedFile, match=match):
        ex.load_learned(path)


def test_table_inconsistent_with_theta_is_rejected(saved):
    """A feedback table that is not the mean of the stored weights is rejected."""
    path, pol = saved
    _rewrite(path, theta=pol.theta + 1e-3)
    with pytest.raises(ex.MalformedLearnedFile, match="not the policy mean"):
        ex.load_learned(path)


def test_wrong_hash_is_rejected(saved):
    """A policy learned on another robot description raises DescriptionMismatch unless allowed."""
    path, _ = saved
    _rewrite(path, description_hash=np.array("0" * 64))
    with pytest.raises(ex.DescriptionMismatch, match="retrain"):
        ex.load_learned(path)
    assert ex.load_learned(path, check_hash=False).description_hash == "0" * 64


def test_wrong_version_is_rejected(saved):
    """Another format version raises LearnedVersionError naming both versions."""
    path, _ = saved
    _rewrite(path, format_version=np.array(2, dtype=np.int64))
    with pytest.raises(ex.LearnedVersionError, match="version 2 is not supported"):
        ex.load_learned(path)


def test_not_a_zip_and_missing_file_are_rejected(tmp_path):
    """Garbage and absent files raise LearnedFileError with the path in the message."""
    p = tmp_path / "x.npz"
    p.write_bytes(b"hello world" * 10)
    with pytest.raises(ex.CorruptLearnedFile, match="x.npz"):
        ex.load_learned(p)
    with pytest.raises(ex.LearnedFileError, match="no such file"):
        ex.load_learned(tmp_path / "absent.npz")


def test_file_holds_no_pickles(saved):
    """Every member is a plain .npy that loads with allow_pickle=False; task is JSON."""
    path, _ = saved
    with zipfile.ZipFile(path) as z:
        assert all(n.endswith(".npy") for n in z.namelist())
    with np.load(path, allow_pickle=False) as z:
        assert json.loads(str(z["task_json"]))["psi"] == pytest.approx(np.pi / 3)


def test_a_multi_run_exports_the_median_run_not_the_best():
    """Of 5 runs the middle one by score is exported; of 4, the lower middle one."""
    from hoapstack.learning.report import median_run

    scores = {"a": 0.05, "b": 0.09, "c": 0.07, "d": 0.02, "e": 0.08}
    assert median_run(list(scores), scores.get) == "c"
    assert median_run(["a", "b", "c", "d"], scores.get) == "a"  # 0.02 0.05 | 0.07 0.09
