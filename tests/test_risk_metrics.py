"""Risk metrics against values computed by hand (written out below), not by the same code."""
import math

import numpy as np
import pytest

from rsrl_eval_node.risk_metrics import (
    bootstrap_ci,
    cvar,
    cvar_conditional_mean,
    entropic_risk,
    mean,
    risk_summary,
    std,
    value_at_risk,
    variance,
)

# One bad episode and nine at the 200-step cap: the atom at VaR matters.
CAPPED = [200, 200, 10, 200, 200, 200, 200, 200, 200, 200]


# ----------------------------------------------------------------------------- ties at the cap
@pytest.mark.parametrize(
    "alpha, var, cv, cond",
    [
        # a n = 1: k = 1, VaR = 10, CVaR = 10 / 1
        (0.1, 10.0, 10.0, 10.0),
        # a n = 1.5: k = 2, VaR = 200; CVaR = (10 + 200 * 0.5) / 1.5 = 110 / 1.5
        # Acerbi-Tasche: (1/0.15) (10/10 + 200 (0.15 - 0.1)) = (1 + 10) / 0.15 = 73.33..
        (0.15, 200.0, 110.0 / 1.5, 1810.0 / 10.0),
        # a n = 2: CVaR = (10 + 200) / 2 = 105; E[R | R <= 200] = all ten = 1810 / 10 = 181
        (0.2, 200.0, 105.0, 181.0),
        # a n = 9: CVaR = (10 + 7 * 200 + 200 * 1) / 9 = 1610 / 9
        (0.9, 200.0, 1610.0 / 9.0, 181.0),
        # a = 1: the mean
        (1.0, 200.0, 181.0, 181.0),
    ],
)
def test_ties_at_cap(alpha, var, cv, cond):
    assert value_at_risk(CAPPED, alpha) == pytest.approx(var, abs=1e-12)
    assert cvar(CAPPED, alpha) == pytest.approx(cv, rel=1e-12)
    assert cvar_conditional_mean(CAPPED, alpha) == pytest.approx(cond, rel=1e-12)


def test_small_tie_example_from_docstring():
    r = [200, 10, 200, 200]
    # VaR_0.5 = x_(2) = 200; CVaR = (10 + 200 * 1) / 2 = 105; E[R | R <= 200] = 610 / 4
    assert cvar(r, 0.5) == pytest.approx(105.0)
    assert cvar_conditional_mean(r, 0.5) == pytest.approx(152.5)


def test_atom_in_the_lower_tail():
    r = [50, 200, 50, 50]
    # a = 0.5: k = 2, VaR = 50, CVaR = (50 + 50) / 2 = 50
    assert value_at_risk(r, 0.5) == 50.0
    assert cvar(r, 0.5) == pytest.approx(50.0)
    # a = 0.9: a n = 3.6, k = 4, VaR = 200, CVaR = (150 + 200 * 0.6) / 3.6 = 270 / 3.6 = 75
    assert value_at_risk(r, 0.9) == 200.0
    assert cvar(r, 0.9) == pytest.approx(75.0)
    assert cvar_conditional_mean(r, 0.9) == pytest.approx(87.5)  # 350 / 4


# ----------------------------------------------------------------------------- n not divisible by 1/a
def test_n7_distinct():
    r = [7, 3, 5, 1, 6, 2, 4]
    # a = 0.1: a n = 0.7, k = 1: VaR = 1, CVaR = 1 * 0.7 / 0.7 = 1
    assert value_at_risk(r, 0.1) == 1.0
    assert cvar(r, 0.1) == pytest.approx(1.0)
    assert cvar_conditional_mean(r, 0.1) == pytest.approx(1.0)
    # a = 0.9: a n = 6.3, k = 7: VaR = 7, CVaR = (1+..+6 + 7 * 0.3) / 6.3 = 23.1 / 6.3 = 11/3
    assert value_at_risk(r, 0.9) == 7.0
    assert cvar(r, 0.9) == pytest.approx(11.0 / 3.0, rel=1e-12)
    assert cvar_conditional_mean(r, 0.9) == pytest.approx(4.0)  # mean of 1..7
    # a = 0.5: a n = 3.5, k = 4: VaR = 4, CVaR = (1 + 2 + 3 + 4 * 0.5) / 3.5 = 16 / 7
    assert value_at_risk(r, 0.5) == 4.0
    assert cvar(r, 0.5) == pytest.approx(16.0 / 7.0, rel=1e-12)
    assert cvar_conditional_mean(r, 0.5) == pytest.approx(2.5)


def test_n7_with_ties():
    r = [3, 1, 4, 1, 5, 9, 2]  # sorted 1 1 2 3 4 5 9
    np.testing.assert_allclose(value_at_risk(r, [0.1, 0.9]), [1.0, 9.0])
    # a = 0.9: (1+1+2+3+4+5 + 9 * 0.3) / 6.3 = 18.7 / 6.3
    np.testing.assert_allclose(cvar(r, [0.1, 0.9]), [1.0, 18.7 / 6.3], rtol=1e-12)
    # E[R | R <= 1] = 1; E[R | R <= 9] = 25 / 7
    np.testing.assert_allclose(cvar_conditional_mean(r, [0.1, 0.9]), [1.0, 25.0 / 7.0], rtol=1e-12)


def test_alpha_times_n_rounding():
    # 0.7 * 10 = 7.000000000000001 in floating point; the quantile is still x_(7)
    r = np.arange(1.0, 11.0)
    assert value_at_risk(r, 0.7) == 7.0
    assert cvar(r, 0.7) == pytest.approx(4.0)  # (1 + .. + 7) / 7


# ----------------------------------------------------------------------------- degenerate samples
def test_single_value():
    r = [42.0]
    assert mean(r) == 42.0
    assert std(r) == 0.0
    assert variance(r) == 0.0
    for a in (0.1, 0.5, 0.9, 1.0):
        assert value_at_risk(r, a) == 42.0
        assert cvar(r, a) == pytest.approx(42.0)
        assert cvar_conditional_mean(r, a) == 42.0
    assert entropic_risk(r, -3.0) == pytest.approx(42.0)
    s = risk_summary(r)
    assert s.n == 1 and s.std == 0.0


def test_all_equal():
    r = [5.0] * 9
    assert std(r) == 0.0
    for a in (0.1, 0.37, 0.9, 1.0):
        assert value_at_risk(r, a) == 5.0
        assert cvar(r, a) == pytest.approx(5.0)
        assert cvar_conditional_mean(r, a) == pytest.approx(5.0)
    assert entropic_risk(r, 7.0) == pytest.approx(5.0)


def test_mean_std_hand():
    r = [2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]
    assert mean(r) == 5.0
    # sum of squared deviations = 9+1+1+1+0+0+4+16 = 32; ddof 1: 32 / 7
    assert variance(r) == pytest.approx(32.0 / 7.0)
    assert std(r) == pytest.approx(math.sqrt(32.0 / 7.0))


def test_alpha_one_is_mean():
    r = np.random.default_rng(3).normal(100.0, 30.0, size=37)
    assert cvar(r, 1.0) == pytest.approx(float(np.sum(r)) / 37.0, rel=1e-12)
    assert cvar_conditional_mean(r, 1.0) == pytest.approx(float(np.sum(r)) / 37.0, rel=1e-12)
    assert value_at_risk(r, 1.0) == float(np.max(r))


# ----------------------------------------------------------------------------- entropic risk
def test_entropic_large_beta_r_finite():
    # (1/1) log((e^0 + e^1000) / 2) = 1000 - log 2 (up to e^-1000)
    v = entropic_risk([0.0, 1000.0], 1.0)
    assert np.isfinite(v) and v == pytest.approx(1000.0 - math.log(2.0), rel=1e-14)
    # (1/-1) log((1 + e^-1000) / 2) = log 2
    v = entropic_risk([0.0, 1000.0], -1.0)
    assert np.isfinite(v) and v == pytest.approx(math.log(2.0), rel=1e-14)
    # |beta R| = 1000 both ways: (1/10) log((e^-1000 + e^1000) / 2) = 100 - log(2)/10
    assert entropic_risk([-100.0, 100.0], 10.0) == pytest.approx(100.0 - math.log(2.0) / 10.0)
    assert entropic_risk([-100.0, 100.0], -10.0) == pytest.approx(-100.0 + math.log(2.0) / 10.0)
    assert entropic_risk([1000.0] * 5, 2.0) == pytest.approx(1000.0)
    assert entropic_risk([-1000.0] * 5, 2.0) == pytest.approx(-1000.0)


def test_entropic_beta_zero_and_limit():
    r = [0.0, 1.0]
    assert entropic_risk(r, 0.0) == 0.5  # exact branch
    # (1/b) log((1 + e^b)/2) = 1/2 + b/8 + O(b^3)
    for b in (1e-4, 1e-6, -1e-6, 1e-9):
        assert entropic_risk(r, b) == pytest.approx(0.5 + b / 8.0, rel=1e-11)
    # bigger spread: mean 100, population variance 10000 -> 100 + b * 10000 / 2
    r = [0.0, 200.0]
    assert entropic_risk(r, 1e-9) == pytest.approx(100.0 + 5e-6, rel=1e-10)
    # monotone in beta: risk-averse below the mean, risk-seeking above
    assert entropic_risk(r, -0.01) < 100.0 < entropic_risk(r, 0.01)


# ----------------------------------------------------------------------------- vectorised shapes
def test_vectorised_shapes_and_rows():
    x = np.array([[7, 3, 5, 1, 6, 2, 4], CAPPED[:7]], dtype=float)  # second row: 200,200,10,200..
    assert np.shape(mean(x)) == (2,)
    assert np.shape(std(x)) == (2,)
    assert np.shape(value_at_risk(x, 0.1)) == (2,)
    assert np.shape(cvar(x, [0.1, 0.5, 0.9])) == (2, 3)
    assert np.shape(cvar_conditional_mean(x, [0.1, 0.9])) == (2, 2)
    assert np.shape(entropic_risk(x, -0.1)) == (2,)
    # row 2 sorted: 10, 200 x 6. a = 0.5: a n = 3.5, k = 4: (10 + 200 + 200 + 200 * 0.5) / 3.5
    np.testing.assert_allclose(cvar(x, 0.5), [16.0 / 7.0, 510.0 / 3.5], rtol=1e-12)
    np.testing.assert_allclose(value_at_risk(x, [0.1, 0.9]), [[1.0, 7.0], [10.0, 200.0]])
    # three axes: [seeds, betas, episodes]
    y = np.random.default_rng(0).normal(size=(4, 3, 11))
    out = cvar(y, 0.1)
    assert out.shape == (4, 3)
    assert out[2, 1] == pytest.approx(cvar(y[2, 1], 0.1))
    s = risk_summary(y)
    assert s.n == 11 and np.shape(s.cvar) == (4, 3, 2) and np.shape(s.mean) == (4, 3)


def test_risk_summary_hand():
    s = risk_summary(CAPPED, alphas=(0.1, 0.9))
    assert s.n == 10
    assert s.mean == pytest.approx(181.0)
    # deviations: -171 once, +19 nine times: 29241 + 9 * 361 = 32490; / 9 = 3610
    assert s.std == pytest.approx(math.sqrt(3610.0))
    np.testing.assert_allclose(s.value_at_risk, [10.0, 200.0])
    np.testing.assert_allclose(s.cvar, [10.0, 1610.0 / 9.0])
    np.testing.assert_allclose(s.cvar_conditional_mean, [10.0, 181.0])
    row = s.as_risk_row(0.5)
    assert row["num_episodes"] == 10 and row["pole_length"] == 0.5
    assert row["cvar"] == pytest.approx([10.0, 1610.0 / 9.0])
    assert all(isinstance(v, float) for v in row["cvar_conditional_mean"])


# ----------------------------------------------------------------------------- bootstrap
def test_bootstrap_contains_true_mean_and_reproducible():
    sample = np.random.default_rng(12345).normal(5.0, 2.0, size=300)
    ci = bootstrap_ci(sample, "mean", confidence=0.95, n_boot=2000, seed=7)
    assert ci.low < 5.0 < ci.high
    assert ci.low <= ci.estimate <= ci.high
    # width ~ 2 * 1.96 * 2 / sqrt(300) = 0.45
    assert 0.3 < ci.high - ci.low < 0.6
    again = bootstrap_ci(sample, "mean", confidence=0.95, n_boot=2000, seed=7)
    assert (again.low, again.high) == (ci.low, ci.high)
    other = bootstrap_ci(sample, "mean", confidence=0.95, n_boot=2000, seed=8)
    assert (other.low, other.high) != (ci.low, ci.high)
    # small blocks give the same draws as one block (same generator stream)
    blocked = bootstrap_ci(sample, "mean", n_boot=2000, seed=7, max_block_elements=1000)
    assert (blocked.low, blocked.high) == (ci.low, ci.high)


def test_bootstrap_vectorised_and_kwargs():
    x = np.random.default_rng(1).normal(0.0, 1.0, size=(3, 50))
    ci = bootstrap_ci(x, "cvar", alpha=[0.1, 0.9], n_boot=300, seed=0)
    assert np.shape(ci.low) == (3, 2) and np.shape(ci.high) == (3, 2)
    assert np.all(ci.low <= ci.high)
    ci = bootstrap_ci(x, lambda s: np.median(s, axis=-1), n_boot=300, seed=0)
    assert np.shape(ci.low) == (3,)
    # a constant sample has a zero-width interval
    ci = bootstrap_ci([3.0] * 10, "std", n_boot=50, seed=0)
    assert ci.low == ci.high == 0.0


# ----------------------------------------------------------------------------- errors
@pytest.mark.parametrize("fn", [mean, std, lambda r: cvar(r, 0.1), lambda r: value_at_risk(r, 0.1),
                                lambda r: cvar_conditional_mean(r, 0.1),
                                lambda r: entropic_risk(r, 0.1), risk_summary])
def test_bad_returns(fn):
    with pytest.raises(ValueError, match="empty"):
        fn([])
    with pytest.raises(ValueError, match="empty"):
        fn(np.zeros((3, 0)))
    with pytest.raises(ValueError, match="NaN"):
        fn([1.0, float("nan"), 2.0])
    with pytest.raises(ValueError, match="inf"):
        fn([1.0, float("inf")])


@pytest.mark.parametrize("alpha", [0.0, -0.1, 1.5, float("nan"), [0.1, 0.0], []])
def test_bad_alpha(alpha):
    with pytest.raises(ValueError, match="alpha"):
        cvar([1.0, 2.0], alpha)
    with pytest.raises(ValueError, match="alpha"):
        value_at_risk([1.0, 2.0], alpha)


def test_bad_bootstrap_args():
    with pytest.raises(ValueError, match="confidence"):
        bootstrap_ci([1.0, 2.0], "mean", confidence=1.0)
    with pytest.raises(ValueError, match="statistic"):
        bootstrap_ci([1.0, 2.0], "median")
    with pytest.raises(ValueError, match="beta"):
        entropic_risk([1.0], float("nan"))
