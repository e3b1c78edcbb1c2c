"""Tests of the RBF features and the Gaussian policy."""

import math

import numpy as np
import pytest

from hoapstack.learning.features import FeatureError, RbfFeatures
from hoapstack.learning.policy import GaussianPolicy, PolicyError


def test_features_partition_of_unity_and_peak_at_centres():
    """Normalised features sum to 1 (inside and far outside the box) and peak at their centre."""
    f = RbfFeatures()
    assert f.size == 100 and f.centres.shape == (100, 2)
    rng = np.random.default_rng(0)
    xs = np.column_stack([rng.uniform(-0.2, 0.2, 50), rng.uniform(-3, 8, 50)])
    phi = f(xs)
    assert phi.shape == (50, 100)
    np.testing.assert_allclose(phi.sum(axis=1), 1.0, atol=1e-12)
    assert np.all(phi >= 0)
    for i in (0, 37, 99):
        assert int(np.argmax(f(f.centres[i]))) == i


def test_features_grid_is_even_and_widths_are_the_spacing():
    """Centres lie on the even 10 x 10 grid over the configured box; widths equal the spacing."""
    f = RbfFeatures(com_range=(-0.03, 0.06), t_range=(0.5, 4.0))
    cx, ct = f.axes
    np.testing.assert_allclose(np.diff(cx), 0.01)
    np.testing.assert_allclose(np.diff(ct), 3.5 / 9)
    np.testing.assert_allclose(f.widths, [0.01, 3.5 / 9])
    assert f.centres[0].tolist() == [-0.03, 0.5] and np.allclose(f.centres[-1], [0.06, 4.0])
    g = RbfFeatures.from_params(f.params())
    np.testing.assert_array_equal(g.centres, f.centres)


def test_features_reject_bad_input():
    """Bad ranges and wrongly shaped or non-finite states raise FeatureError."""
    with pytest.raises(FeatureError, match="hi > lo"):
        RbfFeatures(com_range=(0.1, 0.0))
    with pytest.raises(FeatureError, match="shape"):
        RbfFeatures()(np.zeros(3))
    with pytest.raises(FeatureError, match="finite"):
        RbfFeatures()([np.nan, 1.0])


@pytest.mark.parametrize("learn_sigma", [False, True])
def test_grad_log_prob_matches_finite_differences(learn_sigma):
    """d log pi / d params equals central finite differences of log pi."""
    rng = np.random.default_rng(1)
    pol = GaussianPolicy(RbfFeatures(), sigma=0.03, learn_sigma=learn_sigma,
                         theta=rng.normal(0, 0.05, 100))
    for _ in range(5):
        x = np.array([rng.uniform(-0.05, 0.05), rng.uniform(0, 4.5)])
        a = pol.sample(x, rng)
        g = pol.grad_log_prob(x, a)
        p0, h = pol.params, 1e-6
        fd = np.empty_like(p0)
        for i in range(len(p0)):
            e = np.zeros_like(p0)
            e[i] = h
            pol.params = p0 + e
            up = pol.log_prob(x, a)
            pol.params = p0 - e
            fd[i] = (up - pol.log_prob(x, a)) / (2 * h)
        pol.params = p0
        np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-6)


def test_policy_samples_have_the_stated_distribution():
    """Samples have mean theta^T phi(x) and std sigma; log_prob is the Gaussian density."""
    rng = np.random.default_rng(2)
    pol = GaussianPolicy(RbfFeatures(), sigma=0.02, theta=rng.normal(0, 0.1, 100))
    x = np.array([0.01, 2.0])
    a = np.array([pol.sample(x, rng) for _ in range(20000)])
    mu = pol.mean(x)
    assert abs(a.mean() - mu) < 4 * 0.02 / math.sqrt(20000)
    assert abs(a.std() - 0.02) < 0.001
    z = 0.5
    expected = -0.5 * z * z - math.log(0.02 * math.sqrt(2 * math.pi))
    assert pol.log_prob(x, mu + z * 0.02) == pytest.approx(expected)


def test_policy_rejects_bad_params():
    """Wrong shapes and non-finite parameters raise PolicyError; learned sigma stays in bounds."""
    pol = GaussianPolicy(RbfFeatures(), learn_sigma=True)
    with pytest.raises(PolicyError, match="shape"):
        pol.params = np.zeros(100)
    with pytest.raises(PolicyError, match="finite"):
        pol.params = np.full(101, np.nan)
    pol.params = np.append(np.zeros(100), 50.0)
    assert pol.sigma == pytest.approx(0.2)
