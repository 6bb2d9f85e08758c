"""Tests behind the report's verdicts: seed-bootstrap differences with p-values, Holm's correction,
and Wilson intervals for fractions of seeds.

A claim of the report (e.g. "risk aversion keeps CVaR_0.1 up") has several items (one per pole
length x beta, or per beta). Each item's difference gets a 95 % percentile-bootstrap CI over seeds
and the p-value that inverts it (the smallest level at which the two-sided percentile interval
leaves out 0). The items of one claim are a family: an item is called significant only if its
Holm-adjusted p-value is below 0.05 (Holm 1979, step-down: it controls the chance of any false
"supported" in the family and is uniformly more powerful than Bonferroni). Holm is a few lines and
needs no library (statsmodels' multipletests(method="holm") gives the same numbers).
"""
from __future__ import annotations

import math
from typing import Dict, Optional, Sequence

import numpy as np

from rsrl_eval_node.risk_metrics import percentile_bootstrap

N_BOOT = 4000
LEVEL = 0.05


def bootstrap_p_value(boots: np.ndarray) -> float:
    """Two-sided p-value of "the statistic is 0" from its bootstrap distribution: twice the smaller
    tail beyond 0, with the +1 correction that keeps it above 0 ((count + 1) / (n_boot + 1))."""
    boots = np.asarray(boots, dtype=float)
    below, above = int((boots <= 0).sum()), int((boots >= 0).sum())
    return float(min(1.0, 2.0 * (min(below, above) + 1) / (boots.size + 1)))


def mean_difference(values: np.ndarray, seed: int = 0, n_boot: int = N_BOOT) -> Dict[str, float]:
    """Mean of per-seed (paired) differences, its 95 % percentile CI over seeds and its p-value."""
    v = np.asarray(values, dtype=float)
    if v.size < 2:
        est = float(v.mean()) if v.size else float("nan")
        return {"estimate": est, "low": float("nan"), "high": float("nan"), "n": int(v.size), "p": float("nan")}
    boot = percentile_bootstrap(lambda idx: v[idx].mean(axis=1), v.size, n_boot=n_boot, seed=seed)
    return {"estimate": float(v.mean()), "low": float(boot.low), "high": float(boot.high), "n": int(v.size),
            "p": bootstrap_p_value(boot.distribution)}


def two_sample_difference(a: np.ndarray, b: np.ndarray, statistic=np.mean, seed: int = 0,
                          n_boot: int = N_BOOT) -> Dict[str, float]:
    """statistic(a) - statistic(b), each sample resampled on its own (unpaired), CI and p-value."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    est = float(statistic(a) - statistic(b)) if a.size and b.size else float("nan")
    if a.size < 2 or b.size < 2:
        return {"estimate": est, "low": float("nan"), "high": float("nan"), "n": int(min(a.size, b.size)),
                "p": float("nan")}
    boot = percentile_bootstrap(lambda i, j: statistic(a[i], axis=1) - statistic(b[j], axis=1),
                                (a.size, b.size), n_boot=n_boot, seed=seed)
    return {"estimate": est, "low": float(boot.low), "high": float(boot.high), "n": int(min(a.size, b.size)),
            "p": bootstrap_p_value(boot.distribution)}


def holm(p_values: Sequence[float]) -> np.ndarray:
    """Holm-adjusted p-values (same order as given); NaN (untested items) stay NaN and do not count."""
    p = np.asarray(p_values, dtype=float)
    out = np.full(p.shape, np.nan)
    tested = np.flatnonzero(~np.isnan(p))
    m = tested.size
    running = 0.0
    for rank, i in enumerate(tested[np.argsort(p[tested], kind="stable")]):
        running = max(running, min(1.0, (m - rank) * p[i]))
        out[i] = running
    return out


def verdict_word(diff: Dict[str, float], p_holm: Optional[float], higher_is: str = "supported") -> str:
    """"supported" / "contradicted" / "n.s." for a difference whose sign `higher_is` names, decided
    by the Holm-adjusted p-value (the raw CI is shown beside it)."""
    other = "contradicted" if higher_is == "supported" else "supported"
    if p_holm is None or math.isnan(p_holm) or p_holm >= LEVEL:
        return "n.s."
    return higher_is if diff["estimate"] > 0 else other


def wilson_interval(successes, n, z: float = 1.959963984540054):
    """95 % Wilson score interval of a binomial fraction (vectorised over `successes`)."""
    k = np.asarray(successes, dtype=float)
    if n <= 0:
        return np.full(k.shape, np.nan), np.full(k.shape, np.nan)
    phat = k / n
    denom = 1.0 + z * z / n
    centre = (phat + z * z / (2 * n)) / denom
    half = z * np.sqrt(phat * (1 - phat) / n + z * z / (4 * n * n)) / denom
    return np.clip(centre - half, 0.0, 1.0), np.clip(centre + half, 0.0, 1.0)
