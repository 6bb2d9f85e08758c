"""Convergence as time-to-threshold with censoring: who reaches the threshold, and how soon.

A seed "reaches" the threshold at the first training episode whose trailing moving average of the
return is at or above it; a seed that never does is censored at the end of training. Two separate
things are then reported, never one number that mixes them:

* the **reached-by-n curve**: the fraction of seeds that have reached the threshold by episode n,
  with a pointwise 95 % Wilson interval (n seeds, a binomial fraction at each episode);
* the **failure fraction**: the seeds that never reach it, with its Wilson interval;
* and, among the seeds that reach it, the **median episode** at which they do.

(Counting a censored seed as train_episodes + 1 and averaging, as the report used to, makes the
average mostly a restatement of the failure fraction.)
"""
from __future__ import annotations

from typing import Dict

import numpy as np

from .inference import wilson_interval


def moving_average(x: np.ndarray, window: int) -> np.ndarray:
    """Trailing mean over the last `window` entries of the last axis (fewer at the start)."""
    x = np.asarray(x, dtype=float)
    c = np.cumsum(x, axis=-1)
    out = c.copy()
    w = int(window)
    if x.shape[-1] > w:
        out[..., w:] = c[..., w:] - c[..., :-w]
    n = np.minimum(np.arange(1, x.shape[-1] + 1), w)
    return out / n


def episodes_to_threshold(train: np.ndarray, threshold: float, window: int) -> np.ndarray:
    """[K] first episode (1-based) whose trailing moving average reaches threshold; N+1 if never."""
    ma = moving_average(train, window)
    hit = ma >= threshold
    return np.where(hit.any(axis=1), hit.argmax(axis=1) + 1, train.shape[1] + 1)


def reached_by_curve(first: np.ndarray, n_episodes: int) -> Dict[str, np.ndarray]:
    """{"episode" [N], "fraction" [N], "low" [N], "high" [N]}: fraction of seeds reached by episode n."""
    first = np.asarray(first)
    episodes = np.arange(1, n_episodes + 1)
    reached = (first[None, :] <= episodes[:, None]).sum(axis=1)
    low, high = wilson_interval(reached, first.size)
    return {"episode": episodes, "fraction": reached / max(first.size, 1), "low": low, "high": high}


def failure_fraction(first: np.ndarray, n_episodes: int) -> Dict[str, float]:
    """The fraction of seeds that never reach the threshold in n_episodes, with its Wilson interval."""
    first = np.asarray(first)
    never = int((first > n_episodes).sum())
    low, high = wilson_interval(np.array(never), first.size)
    return {"estimate": never / max(first.size, 1), "low": float(low), "high": float(high),
            "never": never, "seeds": int(first.size)}
