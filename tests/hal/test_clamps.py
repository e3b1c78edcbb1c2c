"""The compiled clamps give the module docstring's clips, bit for bit, and count each one."""

import numpy as np

from hoapstack.hal.clamps import SafetyClamp, kernels
from hoapstack.hal.types import JointCommand


def test_the_kernels_are_the_clips_of_the_docstring():
    clamp_targets, clamp_rates = kernels()  # compiled
    rng = np.random.default_rng(3)
    n = 21
    lower, upper = -rng.uniform(0.5, 2.0, n), rng.uniform(0.5, 2.0, n)
    delta, limit = rng.uniform(0.001, 0.02, n), rng.uniform(1.0, 6.0, n)
    steps, positions, rates = (np.zeros(n, dtype=np.int64) for _ in range(3))
    expected = np.zeros((3, n), dtype=np.int64)
    for _ in range(200):
        previous = rng.uniform(lower - 0.01, upper + 0.01)
        target = previous + rng.normal(0.0, 0.02, n)
        raw = rng.normal(0.0, 4.0, n)
        stepped = np.clip(target, previous - delta, previous + delta)
        q = np.clip(stepped, lower, upper)
        dq = np.clip(raw, -limit, limit)
        expected += [stepped != target, q != stepped, dq != raw]
        assert np.array_equal(clamp_targets(target, previous, delta, lower, upper, steps,
                                            positions), q)
        assert np.array_equal(clamp_rates(raw, limit, rates), dq)
    assert np.array_equal(np.stack([steps, positions, rates]), expected)
    assert expected.sum(axis=1).min() > 20  # every clip acted, often


def test_read_only_and_strided_commands_are_clamped_alike():
    """A command in read-only or strided arrays (a replayed log's) is clamped as a fresh one."""
    names = tuple(f"j{i}" for i in range(4))
    clamps = [SafetyClamp(names, -np.ones(4), np.ones(4), np.full(4, 2.0), 0.001, 0.01)
              for _ in range(3)]
    for clamp in clamps:
        clamp.reset(np.zeros(4))
    target = np.array([0.5, -0.004, 2.0, -2.0])
    frozen = target.copy()
    frozen.setflags(write=False)
    strided = np.repeat(target, 2)[::2]
    out = [clamp.apply(JointCommand(t, t * 10)) for clamp, t in
           zip(clamps, (target, frozen, strided), strict=True)]
    for command in out:
        assert np.array_equal(command.q_target, [0.002, -0.002, 0.002, -0.002])
        assert np.array_equal(command.dq_ff, [2.0, -0.04, 2.0, -2.0])
    assert [c.counts.total for c in clamps] == [7, 7, 7]
