"""What the authors' plot scripts compute, so that the report can show it beside the project's statistics.

Their `plot-cartpole-ll.py` / `plot-acrobot-ll.py` / `plot-cartpole-bb.py` (github
MavridisChristos/RiskSensitiveRL, described here, none of it copied) do, for each beta:

* for each learning rate, pool the test returns of all seeds and episodes at a pole length, and take
      mean      = x.mean()
      CVaR_0.1  = x[x <= np.quantile(x, 0.1)].mean()
      CVaR_0.9  = x[x <= np.quantile(x, 0.9)].mean()
  `np.quantile` interpolates linearly between order statistics, and the conditional mean keeps every
  return at or below it. With fewer than 10 % of the episodes below the cap the 0.1-quantile IS the
  cap and "CVaR_0.1" is the plain mean (99 failures in 1,000: 188.8, where the Acerbi-Tasche CVaR_0.1
  is 87.5);
* then, per pole length and per metric separately, the maximum over learning rates (their running
  max starts at 0 on CartPole and at -200 on Acrobot, below any return, so it is a plain maximum).
  So one plotted curve can mix learning rates from point to point, and the mean and CVaR_0.1 of one
  point can come from different learning rates.

Claims 2 and 3 rest on the paper's training figures (tt), which draw, at "the best-performing
learning rate [...] chosen based on visual inspection of the learning curves", the mean over the
seeds of each seed's moving-average training return. `authors_training_curves` draws that curve at
every lr and stands in for the visual choice with a stated one: the lr whose curve ends highest.
Claim 3 then reads as "whose curve crosses the threshold first", claim 2 as "whose curve ends
lower" (AUTHORS_FIGURE). Those seeds both choose the lr and show the curve, as in the paper.

Everything that shows these numbers labels them AUTHORS_PLOT or AUTHORS_FIGURE. The project's own statistics are the
Acerbi-Tasche CVaR (rsrl_eval_node.risk_metrics.cvar) of the pooled returns ("pooled CVaR") and the
mean over seeds of each seed's CVaR with a seed-bootstrap CI ("seed-mean CVaR"), at each beta's
selected learning rate (claims.select_lrs).
"""
from __future__ import annotations

from typing import Any, Dict, Optional

import numpy as np

from .survival import moving_average

AUTHORS_PLOT = "as the authors' plot computes it"
AUTHORS_FIGURE = "as the authors' training figure shows it"
METRICS = ("mean", "cvar_0.1", "cvar_0.9")
METRIC_LABELS = {"mean": "mean", "cvar_0.1": "CVaR_0.1", "cvar_0.9": "CVaR_0.9"}


def authors_conditional_mean(returns: np.ndarray, alpha: float) -> float:
    """x[x <= np.quantile(x, alpha)].mean() of a 1-D sample: their plot's "CVaR_alpha"."""
    x = np.asarray(returns, dtype=float).ravel()
    if x.size == 0:
        raise ValueError("returns is empty")
    return float(x[x <= np.quantile(x, alpha)].mean())


def authors_metrics(pooled: np.ndarray) -> Dict[str, float]:
    """mean, CVaR_0.1, CVaR_0.9 of one pooled sample, each as their plot computes it."""
    x = np.asarray(pooled, dtype=float).ravel()
    return {"mean": float(x.mean()), "cvar_0.1": authors_conditional_mean(x, 0.1),
            "cvar_0.9": authors_conditional_mean(x, 0.9)}


def authors_plot_table(group: Dict[str, Any]) -> Optional[Dict[float, Dict[str, Any]]]:
    """beta -> {"per_lr": {lr: {metric: [L]}}, metric: [L] (max over lrs), metric + "_lr": [L] (its lr)}.

    None when the group carries no raw test returns (a results folder committed before
    test_returns.npz was kept): these pooled statistics cannot be computed from per-seed summaries.
    """
    test = group.get("test_returns")
    if test is None:
        return None
    spec, rows = group["spec"], group["agents"]
    out: Dict[float, Dict[str, Any]] = {}
    for beta in sorted(spec.betas):
        per_lr: Dict[float, Dict[str, np.ndarray]] = {}
        for lr in spec.lrs:
            ks = [r["agent"] for r in rows if r["beta"] == beta and r["lr"] == lr]
            cells = [authors_metrics(test[ks, li]) for li in range(len(spec.test_lengths))]
            per_lr[lr] = {m: np.array([c[m] for c in cells]) for m in METRICS}
        entry: Dict[str, Any] = {"per_lr": per_lr}
        lrs = list(spec.lrs)
        for m in METRICS:
            stacked = np.stack([per_lr[lr][m] for lr in lrs])          # [lrs, L]
            best = stacked.argmax(axis=0)                             # first maximum: ties -> earlier lr
            entry[m] = stacked.max(axis=0)
            entry[m + "_lr"] = np.array([lrs[i] for i in best])
        out[beta] = entry
    return out


def authors_training_curves(group: Dict[str, Any]) -> Dict[float, Dict[str, Any]]:
    """beta -> {"per_lr": {lr: curve [n]}, "lr", "curve" [n], "end"}: per lr, the mean over the
    measuring seeds of each seed's moving-average training return (spec.moving_average) over the
    beta's own budget; "lr" is the one whose curve ends highest (ties: the smaller lr), "end" its
    last value. Needs only the training returns, so every results folder has it."""
    spec, rows, train = group["spec"], group["agents"], np.asarray(group["train_returns"], dtype=float)
    out: Dict[float, Dict[str, Any]] = {}
    for beta in sorted(spec.betas):
        n = spec.episodes_for(beta)
        per_lr = {}
        for lr in sorted(spec.lrs):
            ks = [r["agent"] for r in rows if r["beta"] == beta and r["lr"] == lr]
            if ks:
                per_lr[lr] = moving_average(train[ks, :n], spec.moving_average).mean(axis=0)
        best = max(per_lr, key=lambda lr: (per_lr[lr][-1], -lr))
        out[beta] = {"per_lr": per_lr, "lr": best, "curve": per_lr[best], "end": float(per_lr[best][-1])}
    return out


def first_crossing(curve: np.ndarray, threshold: float, horizon: int) -> Optional[int]:
    """The first episode (1-based) within `horizon` at which the curve is at or above threshold."""
    hit = np.flatnonzero(np.asarray(curve[:horizon]) >= threshold)
    return int(hit[0]) + 1 if hit.size else None
