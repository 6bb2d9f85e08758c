"""Risk metrics of episode returns (pure numpy, no ROS).

Conventions
-----------
* Returns are **higher-is-better**; every tail here is the **lower** tail (the bad episodes).
* Every function works on the **last axis**: a ``[agents, episodes]`` array gives one value per
  agent; a 1-D array gives a scalar (as a numpy float).
* ``alpha`` may be a scalar or a 1-D sequence of levels in (0, 1]; a sequence adds a trailing
  axis of length ``len(alpha)`` to the result.
* Invalid input raises ``ValueError``: an empty sample, NaN/inf, alpha outside (0, 1].

Definitions (empirical distribution F of the n returns, sorted x_(1) <= ... <= x_(n))
-----------------------------------------------------------------------------------
* ``value_at_risk``: VaR_a = inf{r : F(r) >= a} = x_(k) with k = ceil(a n).
  (The paper writes ``P(R <= r) > a`` with a strict inequality; the two differ only when a n is
  an integer, where the strict version takes x_(k+1). The rsrl_msgs/RiskRow definition and this
  module use ``>=``, the usual lower quantile.)
* ``cvar``: Acerbi-Tasche expected shortfall, the mean of the worst a-fraction of the
  probability mass, exact with ties::

      CVaR_a = (1/a) * ( sum_{x_i < VaR_a} x_i / n  +  VaR_a * (a - F(VaR_a-)) )

  i.e. the atom at VaR_a gets the fractional weight a - F(VaR_a-). Computed as
  ``(sum_{i<k} x_(i) + x_(k) * (a n - (k - 1))) / (a n)``, which is the same number (the tied
  copies of VaR_a among the first k-1 order statistics make up the difference). a = 1 gives the
  mean; CVaR_a <= mean always; it is continuous and non-decreasing in a.
* ``cvar_conditional_mean``: the paper's plug-in estimator E[R | R <= VaR_a] (its eq. cvar).
  With an atom at VaR_a (e.g. many episodes hitting the step cap) it averages *all* returns
  <= VaR_a, i.e. it gives the atom weight F(VaR_a) - F(VaR_a-) instead of a - F(VaR_a-), so it is
  biased towards VaR_a (upwards for the lower tail) and jumps as a crosses the atom.

Floating point: a n is computed as ``alpha * n``; to keep e.g. 0.7 * 10 = 7.000000000000001 from
moving k to 8, k = ceil(a n - 1e-9).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Callable, Dict, Sequence, Tuple, Union

import numpy as np

ArrayLike = Union[np.ndarray, Sequence[float], float]

_K_EPS = 1e-9  # tolerance on alpha * n before ceil (see module docstring)

__all__ = [
    "mean",
    "variance",
    "std",
    "value_at_risk",
    "cvar",
    "cvar_conditional_mean",
    "entropic_risk",
    "percentile_bootstrap",
    "Bootstrap",
    "bootstrap_ci",
    "BootstrapCI",
    "risk_summary",
    "RiskSummary",
]


# ----------------------------------------------------------------------------- validation
def _as_returns(returns: ArrayLike) -> np.ndarray:
    """Float array with at least one axis; last axis non-empty and all values finite."""
    x = np.asarray(returns, dtype=np.float64)
    if x.ndim == 0:
        x = x.reshape(1)
    if x.shape[-1] == 0:
        raise ValueError("returns is empty: need at least one return along the last axis")
    if not np.all(np.isfinite(x)):
        bad = "NaN" if np.any(np.isnan(x)) else "inf"
        raise ValueError(f"returns contains {bad}; every return must be finite")
    return x


def _as_alpha(alpha: Union[float, Sequence[float], np.ndarray]) -> Tuple[np.ndarray, bool]:
    """(levels as a 1-D array, whether the caller passed a scalar)."""
    a = np.asarray(alpha, dtype=np.float64)
    scalar = a.ndim == 0
    a = a.reshape(-1)
    if a.ndim != 1 or a.size == 0:
        raise ValueError("alpha must be a scalar or a non-empty 1-D sequence")
    if not np.all(np.isfinite(a)) or np.any(a <= 0.0) or np.any(a > 1.0):
        raise ValueError(f"alpha must lie in (0, 1], got {alpha!r}")
    return a, scalar


def _finish(values: np.ndarray, scalar_alpha: bool) -> Any:
    """values has the alpha axis last; drop it for a scalar alpha, unwrap 0-d arrays."""
    if scalar_alpha:
        values = values[..., 0]
    return values[()] if values.ndim == 0 else values


def _tail_index(n: int, a: np.ndarray) -> np.ndarray:
    """k = ceil(a n) (1-based), clipped to [1, n], one per level."""
    k = np.ceil(a * n - _K_EPS).astype(np.int64)
    return np.clip(k, 1, n)


# ----------------------------------------------------------------------------- moments
def mean(returns: ArrayLike) -> Any:
    """Sample mean along the last axis."""
    x = _as_returns(returns)
    return _unwrap(x.mean(axis=-1))


def variance(returns: ArrayLike) -> Any:
    """Sample variance with ddof = 1 along the last axis; 0 for a single value."""
    x = _as_returns(returns)
    n = x.shape[-1]
    if n == 1:
        return _unwrap(np.zeros(x.shape[:-1]))
    return _unwrap(x.var(axis=-1, ddof=1))


def std(returns: ArrayLike) -> Any:
    """Sample standard deviation with ddof = 1 along the last axis; 0 for a single value."""
    return _unwrap(np.sqrt(np.asarray(variance(returns))))


def _unwrap(v: np.ndarray) -> Any:
    v = np.asarray(v)
    return v[()] if v.ndim == 0 else v


# ----------------------------------------------------------------------------- tail metrics
def value_at_risk(returns: ArrayLike, alpha: Union[float, Sequence[float], np.ndarray]) -> Any:
    """Lower alpha-quantile VaR_a = inf{r : F(r) >= a} of the empirical distribution.

    Equals the k-th smallest return with k = ceil(a n); a = 1 gives the maximum.
    """
    x = _as_returns(returns)
    a, scalar = _as_alpha(alpha)
    xs = np.sort(x, axis=-1)
    k = _tail_index(xs.shape[-1], a)
    return _finish(xs[..., k - 1], scalar)


def cvar(returns: ArrayLike, alpha: Union[float, Sequence[float], np.ndarray]) -> Any:
    """Lower-tail CVaR_a (Acerbi-Tasche expected shortfall): mean of the worst a-fraction.

    Exact with ties: the atom at VaR_a is weighted by a - F(VaR_a-), see the module docstring.
    a = 1 gives the mean. Differs from :func:`cvar_conditional_mean` when returns tie at VaR_a.
    """
    x = _as_returns(returns)
    a, scalar = _as_alpha(alpha)
    xs = np.sort(x, axis=-1)
    n = xs.shape[-1]
    k = _tail_index(n, a)  # [L]
    # csum[..., j] = sum of the j smallest returns (csum[..., 0] = 0)
    csum = np.concatenate([np.zeros(xs.shape[:-1] + (1,)), np.cumsum(xs, axis=-1)], axis=-1)
    an = a * n
    full = csum[..., k - 1]  # sum_{i < k} x_(i)
    frac = an - (k - 1)  # weight of x_(k), in (0, 1] (up to the ceil tolerance)
    out = (full + xs[..., k - 1] * frac) / an
    return _finish(out, scalar)


def cvar_conditional_mean(returns: ArrayLike, alpha: Union[float, Sequence[float], np.ndarray]) -> Any:
    """The paper's plug-in CVaR estimator E[R | R <= VaR_a] (eq. cvar of the paper).

    The mean of *all* returns <= VaR_a. Without ties at VaR_a it equals the mean of the
    ceil(a n) worst returns; with an atom at VaR_a (e.g. many episodes at the step cap) it
    includes every tied return, so it weights the atom by its full mass F(VaR_a) - F(VaR_a-)
    rather than a - F(VaR_a-) and is pulled towards VaR_a compared with :func:`cvar`
    (e.g. [10, 200, 200, 200] at a = 0.5: this gives 152.5, cvar gives 105).
    """
    x = _as_returns(returns)
    a, scalar = _as_alpha(alpha)
    var = np.asarray(value_at_risk(x, a))  # [..., L]
    mask = x[..., None, :] <= var[..., :, None]  # [..., L, n]
    total = np.sum(np.where(mask, x[..., None, :], 0.0), axis=-1)
    count = np.sum(mask, axis=-1)  # >= 1: VaR_a is one of the returns
    return _finish(total / count, scalar)


def entropic_risk(returns: ArrayLike, beta: float) -> Any:
    """Entropic risk (1/beta) log E[exp(beta R)] of the empirical distribution.

    Computed in the log domain, so |beta R| in the thousands stays finite:
    (1/beta) [m + log mean exp(beta R - m)] with m = max(beta R). The inner log-mean-exp uses
    log1p(mean(expm1(.))) when that mean is close to 0 (small |beta| spread), which keeps the
    result accurate as beta -> 0, where it tends to mean + beta Var/2. beta = 0 returns the mean
    exactly. beta < 0 is risk-averse (towards the minimum), beta > 0 risk-seeking.
    """
    x = _as_returns(returns)
    b = float(beta)
    if not np.isfinite(b):
        raise ValueError(f"beta must be finite, got {beta!r}")
    if b == 0.0:
        return _unwrap(x.mean(axis=-1))
    z = b * x
    m = np.max(z, axis=-1, keepdims=True)
    d = z - m  # <= 0
    em1 = np.mean(np.expm1(d), axis=-1)  # in (-1, 0]
    with np.errstate(divide="ignore"):
        via_log1p = np.log1p(em1)
        via_log = np.log(np.mean(np.exp(d), axis=-1))
    lme = np.where(em1 > -0.5, via_log1p, via_log)
    return _unwrap((m[..., 0] + lme) / b)


# ----------------------------------------------------------------------------- bootstrap
_NAMED_STATISTICS: Dict[str, Callable[..., Any]] = {
    "mean": mean,
    "std": std,
    "variance": variance,
    "value_at_risk": value_at_risk,
    "var": value_at_risk,
    "cvar": cvar,
    "cvar_conditional_mean": cvar_conditional_mean,
    "entropic_risk": entropic_risk,
}


@dataclass(frozen=True)
class Bootstrap:
    """A percentile bootstrap: the statistic of every resample (resamples on axis 0) and the
    percentile interval of that distribution (arrays follow the statistic's shape)."""

    distribution: np.ndarray
    low: Any
    high: Any
    confidence: float
    n_boot: int


def _percentile_levels(confidence: float) -> Tuple[float, float]:
    """The interval's two percentiles, 50 (1 - c) and 50 (1 + c), rounded to 10 decimals so that
    c = 0.95 gives exactly 2.5 and 97.5 (1 - 0.95 is 0.050000000000000044 in binary)."""
    c = float(confidence)
    if not (0.0 < c < 1.0):
        raise ValueError(f"confidence must lie in (0, 1), got {confidence!r}")
    return round(50.0 * (1.0 - c), 10), round(50.0 * (1.0 + c), 10)


def percentile_bootstrap(
    statistic: Callable[..., Any],
    sizes: Union[int, Sequence[int]],
    *,
    n_boot: int = 2000,
    seed: Union[int, np.random.Generator, None] = 0,
    confidence: float = 0.95,
    block: Union[int, None] = None,
) -> Bootstrap:
    """The project's one percentile bootstrap: every CI of the evaluator and of rsrl_research.

    ``sizes`` gives the size of each independently resampled sample (an int for one sample).
    For each block of b resamples (b = ``block``, default all ``n_boot`` in one block), one index
    array ``rng.integers(0, size, (b, size))`` is drawn per sample, in the order of ``sizes``, and
    ``statistic(*indices)`` must return the statistic of those b resamples on axis 0 (shape
    ``(b,) + anything``). So the caller chooses what a resample is made of: the episodes of one
    sample (``x[..., idx]``), whole seeds with all their episodes, two unpaired groups, or one
    index array shared by two paired samples. The interval is the (50 (1 - c), 50 (1 + c))
    percentiles of the distribution (numpy's default linear interpolation; the percentile method of
    ``scipy.stats.bootstrap``). ``seed``: an int (``np.random.default_rng(seed)``), a Generator,
    or None. Same seed, same distribution, whatever the block size.
    """
    lo_q, hi_q = _percentile_levels(confidence)
    n_boot = int(n_boot)
    if n_boot < 1:
        raise ValueError(f"n_boot must be >= 1, got {n_boot}")
    ns = [int(sizes)] if isinstance(sizes, int | np.integer) else [int(n) for n in sizes]
    if not ns or min(ns) < 1:
        raise ValueError(f"every sample needs at least one element, got sizes {sizes!r}")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    block = n_boot if block is None else max(1, min(n_boot, int(block)))
    draws = []
    done = 0
    while done < n_boot:
        b = min(block, n_boot - done)
        draws.append(np.asarray(statistic(*[rng.integers(0, n, size=(b, n)) for n in ns])))
        done += b
    boot = draws[0] if len(draws) == 1 else np.concatenate(draws, axis=0)
    return Bootstrap(
        distribution=boot,
        low=_unwrap(np.percentile(boot, lo_q, axis=0)),
        high=_unwrap(np.percentile(boot, hi_q, axis=0)),
        confidence=float(confidence),
        n_boot=n_boot,
    )


@dataclass(frozen=True)
class BootstrapCI:
    """Percentile-bootstrap confidence interval (arrays follow the statistic's shape)."""

    estimate: Any  # statistic of the original sample
    low: Any
    high: Any
    confidence: float
    n_boot: int


def bootstrap_ci(
    returns: ArrayLike,
    statistic: Union[str, Callable[..., Any]] = "mean",
    *,
    confidence: float = 0.95,
    n_boot: int = 2000,
    seed: Union[int, np.random.Generator, None] = 0,
    max_block_elements: int = 4_000_000,
    **statistic_kwargs: Any,
) -> BootstrapCI:
    """Percentile bootstrap CI of ``statistic`` over the last axis, seeded and vectorised.

    ``statistic`` is a name ("mean", "std", "variance", "value_at_risk"/"var", "cvar",
    "cvar_conditional_mean", "entropic_risk") or a callable that reduces the last axis (any
    function of this module qualifies); extra keyword arguments go to it, e.g.
    ``bootstrap_ci(r, "cvar", alpha=0.1)``. Resamples (n_boot of them, each n draws with
    replacement from the same episodes of each batch row) are evaluated in blocks of at most
    ``max_block_elements`` array elements, each block in one vectorised call. The interval is
    the 50 (1 - c) and 50 (1 + c) percentiles of the bootstrap distribution
    (:func:`percentile_bootstrap`). Same seed, same interval.
    """
    x = _as_returns(returns)
    _percentile_levels(confidence)
    if isinstance(statistic, str):
        try:
            fn = _NAMED_STATISTICS[statistic]
        except KeyError:
            raise ValueError(
                f"unknown statistic {statistic!r}; use one of {sorted(_NAMED_STATISTICS)} "
                "or a callable"
            ) from None
    else:
        fn = statistic

    batch_ndim = x.ndim - 1
    estimate = np.asarray(fn(x, **statistic_kwargs))

    def resampled(idx: np.ndarray) -> np.ndarray:
        # x[..., idx] is batch + (b, n); the statistic gives batch + (b,) + extra; resamples first
        return np.moveaxis(np.asarray(fn(x[..., idx], **statistic_kwargs)), batch_ndim, 0)

    per_resample = max(1, int(np.prod(x.shape)))
    boot = percentile_bootstrap(
        resampled,
        x.shape[-1],
        n_boot=n_boot,
        seed=seed,
        confidence=confidence,
        block=max(1, max_block_elements // per_resample),
    )
    return BootstrapCI(
        estimate=_unwrap(estimate),
        low=boot.low,
        high=boot.high,
        confidence=boot.confidence,
        n_boot=boot.n_boot,
    )


# ----------------------------------------------------------------------------- summary
@dataclass(frozen=True)
class RiskSummary:
    """Risk metrics of one sample of returns (or of each batch row, as arrays).

    Field names follow rsrl_msgs/msg/RiskRow; the per-alpha fields have the alpha axis last.
    """

    n: int
    mean: Any
    std: Any
    alphas: Tuple[float, ...]
    value_at_risk: Any
    cvar: Any
    cvar_conditional_mean: Any

    def to_dict(self) -> Dict[str, Any]:
        """Plain Python (lists/floats), e.g. for JSON."""
        return {k: np.asarray(v).tolist() if not isinstance(v, int | tuple) else v
                for k, v in asdict(self).items()}

    def as_risk_row(self, pole_length: float) -> Dict[str, Any]:
        """The fields of one rsrl_msgs/msg/RiskRow (1-D input only) as plain Python values."""
        if np.ndim(self.mean) != 0:
            raise ValueError("as_risk_row needs the summary of a single 1-D sample")
        return {
            "pole_length": float(pole_length),
            "num_episodes": int(self.n),
            "mean": float(self.mean),
            "std": float(self.std),
            "value_at_risk": [float(v) for v in np.asarray(self.value_at_risk)],
            "cvar": [float(v) for v in np.asarray(self.cvar)],
            "cvar_conditional_mean": [float(v) for v in np.asarray(self.cvar_conditional_mean)],
        }


def risk_summary(returns: ArrayLike, alphas: Sequence[float] = (0.1, 0.9)) -> RiskSummary:
    """n, mean, std (ddof 1), and VaR / CVaR / E[R | R <= VaR] at each alpha."""
    x = _as_returns(returns)
    a, _ = _as_alpha(alphas)
    return RiskSummary(
        n=int(x.shape[-1]),
        mean=mean(x),
        std=std(x),
        alphas=tuple(float(v) for v in a),
        value_at_risk=value_at_risk(x, a),
        cvar=cvar(x, a),
        cvar_conditional_mean=cvar_conditional_mean(x, a),
    )
