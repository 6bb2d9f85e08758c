"""The project's one percentile bootstrap (rsrl_eval_node.risk_metrics.percentile_bootstrap, which
bootstrap_ci and every CI of rsrl_research go through) against scipy.stats.bootstrap (percentile
method), and the resampling patterns its callers use. scipy is a test requirement (requirements.txt):
the project's code uses numpy only."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.stats

from rsrl_eval_node.risk_metrics import bootstrap_ci, cvar, percentile_bootstrap

N_BOOT = 4000                     # what claims._ci and rsrl_research.inference use


def sample():
    return np.random.default_rng(12345).normal(5.0, 2.0, size=300)


def scipy_ci(x, statistic, seed):
    res = scipy.stats.bootstrap((x,), statistic, n_resamples=N_BOOT, method="percentile", confidence_level=0.95,
                          vectorized=True, rng=np.random.default_rng(seed))
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


@pytest.mark.parametrize("name, ours, theirs", [
    ("mean", dict(statistic="mean"), lambda s, axis=-1: np.mean(s, axis=axis)),
    ("cvar_0.1", dict(statistic="cvar", alpha=0.1), lambda s, axis=-1: cvar(np.moveaxis(s, axis, -1), 0.1)),
])
def test_same_seed_agrees_with_scipy(name, ours, theirs):
    # scipy draws its resamples as rng.integers(0, n, (n_resamples, n)) from the Generator it is
    # given, as we do: with the same seed both see the same resamples, so the bounds differ only by
    # rounding (scipy's lower percentile is 100 (1 - 0.95) / 2 = 2.5000000000000022, ours exactly
    # 2.5, which moves the interpolated bound by ~1e-14 here). rel 1e-12 leaves room for that and
    # for summation order, and nothing else.
    x = sample()
    ci = bootstrap_ci(x, n_boot=N_BOOT, seed=7, **ours)
    low, high = scipy_ci(x, theirs, seed=7)
    assert ci.low == pytest.approx(low, rel=1e-12) and ci.high == pytest.approx(high, rel=1e-12)


def test_other_seeds_agree_with_scipy_within_monte_carlo_error():
    # Independent resamples: each bound is a Monte Carlo estimate of the 2.5 % / 97.5 % quantile of
    # the bootstrap distribution, N(mean, s^2 / n) here, with standard error
    # sqrt(q (1 - q) / B) / phi(1.96) * s / sqrt(n) = 2.67 s / sqrt(n B) = 0.0049 (s = 2, n = 300,
    # B = 4000); the difference of two independent ones has 0.0069. 0.035 is 5 of those, i.e. a
    # false failure about once in 10^6 runs, yet far below the interval's half-width (0.23): a
    # different method (e.g. basic or BCa on skewed data, or resampling the wrong axis) shows up.
    x = sample()
    ci = bootstrap_ci(x, "mean", n_boot=N_BOOT, seed=1)
    low, high = scipy_ci(x, lambda s, axis=-1: np.mean(s, axis=axis), seed=2)
    assert abs(ci.low - low) < 0.035 and abs(ci.high - high) < 0.035


def test_percentiles_are_exactly_2_5_and_97_5():
    boots = np.random.default_rng(0).normal(size=N_BOOT)
    b = percentile_bootstrap(lambda idx: boots[idx[:, 0]], N_BOOT, n_boot=N_BOOT, seed=0)
    assert (b.low, b.high) == tuple(np.percentile(b.distribution, [2.5, 97.5]))
    assert b.distribution.shape == (N_BOOT,) and b.n_boot == N_BOOT and b.confidence == 0.95


def test_blocks_and_samples_draw_the_callers_streams():
    a, c = np.arange(7.0), np.arange(5.0) * 10
    # two unpaired samples: all of a's indices, then all of c's, from one generator
    rng = np.random.default_rng(3)
    ia, ic = rng.integers(0, 7, (500, 7)), rng.integers(0, 5, (500, 5))
    two = percentile_bootstrap(lambda i, j: a[i].mean(axis=1) - c[j].mean(axis=1), (7, 5), n_boot=500, seed=3)
    np.testing.assert_array_equal(two.distribution, a[ia].mean(axis=1) - c[ic].mean(axis=1))
    # blocks of any size continue the same stream
    one = percentile_bootstrap(lambda i: a[i].mean(axis=1), 7, n_boot=500, seed=3)
    blocked = percentile_bootstrap(lambda i: a[i].mean(axis=1), 7, n_boot=500, seed=3, block=33)
    np.testing.assert_array_equal(one.distribution, blocked.distribution)
    np.testing.assert_array_equal(one.distribution, a[ia].mean(axis=1))


def test_bad_arguments():
    with pytest.raises(ValueError, match="confidence"):
        percentile_bootstrap(lambda i: i.mean(axis=1), 3, confidence=1.0)
    with pytest.raises(ValueError, match="n_boot"):
        percentile_bootstrap(lambda i: i.mean(axis=1), 3, n_boot=0)
    with pytest.raises(ValueError, match="at least one"):
        percentile_bootstrap(lambda i: i.mean(axis=1), 0)
