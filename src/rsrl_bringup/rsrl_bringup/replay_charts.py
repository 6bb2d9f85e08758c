"""The replay's two charts of the evaluation returns, rendered as PNG (matplotlib, Agg).

Rerun 0.41's bar chart has no tick labels or axis titles, and its time-series view plots only
against the timeline the whole viewer is on; a chart against pole length would need the user to
switch timelines (emptying every other view). These charts are images logged static, so they
show on every timeline, with the axes named.

* :func:`risk_chart_png`: mean and CVaR_a of the return against pole length (the rows of the
  evaluator's RiskReport), with the training length marked.
* :func:`distribution_png`: the return distribution at each pole length side by side (one
  histogram per length on a shared return axis), the worst alpha-fraction (below VaR_alpha)
  in red and CVaR_alpha marked, since the lower tail is what risk-sensitivity is about.
"""
from __future__ import annotations

import io
import math
from typing import Dict, List, Optional, Sequence

import numpy as np

DPI = 100
MEAN_COLOUR = "#1f77b4"
TAIL_COLOURS = ("#d62728", "#2ca02c", "#9467bd", "#8c564b")
BODY_COLOUR = "#7f9fbf"


def _pyplot():
    import matplotlib
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt
    return plt


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    _pyplot().close(fig)
    return buf.getvalue()


def risk_chart_png(rows: Sequence[dict], alphas: Sequence[float], title: str,
                   trained_at: Optional[float] = None, values: Optional[Sequence[float]] = None,
                   label: Optional[str] = None, unit: str = "m") -> bytes:
    """Mean and CVaR_a (RiskRow dicts: pole_length, mean, cvar[i] per alpha) vs pole length,
    or vs ``values`` (the rows' values of the swept parameter, axis ``label`` in ``unit``)."""
    plt = _pyplot()
    lengths = list(values) if values is not None else [r["pole_length"] for r in rows]
    fig, ax = plt.subplots(figsize=(7.0, 4.2))
    ax.plot(lengths, [r["mean"] for r in rows], "o-", color=MEAN_COLOUR, label="mean")
    for i, a in enumerate(alphas):
        ax.plot(lengths, [r["cvar"][i] for r in rows], "s--", color=TAIL_COLOURS[i % len(TAIL_COLOURS)],
                label=f"CVaR$_{{{a:g}}}$ (mean of the worst {a:.0%})")
    if trained_at is not None and not math.isnan(trained_at):
        ax.axvline(trained_at, color="grey", linestyle=":", linewidth=1)
        ax.annotate(f"trained at {trained_at:g} {unit}".rstrip(), (trained_at, 0.02), xycoords=("data", "axes fraction"),
                    xytext=(3, 0), textcoords="offset points", color="grey", fontsize=8)
    ax.set_xticks(lengths)
    ax.set_xticklabels([f"{v:g}" for v in lengths])
    ax.set_xlabel(f"{label or 'pole half length [m]'} (evaluation, frozen policy)")
    ax.set_ylabel("return")
    if min([r["mean"] for r in rows] + [c for r in rows for c in r["cvar"]], default=0.0) >= 0:
        ax.set_ylim(bottom=0)  # returns that can be negative (Pendulum's) keep their range
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8, framealpha=0.8)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return _png(fig)


def distribution_png(returns_by_length: Dict[float, List[float]], alpha: float,
                     cvar_by_length: Dict[float, float], var_by_length: Dict[float, float],
                     title: str, label: str = "pole half length [m]", unit: str = "m") -> bytes:
    """The return histogram of each pole length side by side (one column per length, on a
    shared return axis, like a violin plot), the alpha-tail red and CVaR_alpha marked."""
    plt = _pyplot()
    lengths = sorted(returns_by_length)
    everything = np.concatenate([np.asarray(returns_by_length[v], float) for v in lengths])
    lo, hi = float(everything.min()), float(everything.max())
    if hi <= lo:
        hi = lo + 1.0
    edges = np.linspace(lo, hi, 26)
    fig, axes = plt.subplots(1, len(lengths), sharey=True, squeeze=False,
                             figsize=(max(6.0, 1.25 * len(lengths) + 1.2), 4.2))
    for ax, length in zip(axes[0], lengths):
        values = np.asarray(returns_by_length[length], float)
        var = var_by_length.get(length, math.nan)
        # red: the episodes strictly below VaR_alpha; a tie at VaR (many episodes at the cap)
        # stays blue, its fractional share of the tail is in CVaR's value
        below = values < var if not math.isnan(var) else np.zeros(len(values), bool)
        low, _ = np.histogram(values[below], bins=edges)
        rest, _ = np.histogram(values[~below], bins=edges)
        centres, height = (edges[:-1] + edges[1:]) / 2, edges[1] - edges[0]
        ax.barh(centres, low, height=height * 0.9, color=TAIL_COLOURS[0])
        ax.barh(centres, rest, left=low, height=height * 0.9, color=BODY_COLOUR)
        cv = cvar_by_length.get(length, math.nan)
        if not math.isnan(cv):
            ax.axhline(cv, color=TAIL_COLOURS[0], linewidth=1.5)
            ax.annotate(f"{cv:.1f}", (1.0, cv), xycoords=("axes fraction", "data"), xytext=(-2, 2),
                        textcoords="offset points", ha="right", va="bottom", fontsize=8,
                        color=TAIL_COLOURS[0])
        ax.axhline(float(values.mean()), color=MEAN_COLOUR, linewidth=1, linestyle="--")
        ax.set_xlabel(f"{length:g}{' ' + unit if unit else ''}\n(n={len(values)})", fontsize=9)
        ax.set_xticks([])
        for side in ("top", "right"):
            ax.spines[side].set_visible(False)
    axes[0, 0].set_ylabel("return")
    fig.suptitle(f"{title}\nred: episodes below VaR$_{{{alpha:g}}}$ (the worst {alpha:.0%}, "
                 f"ties at VaR in blue); red line CVaR$_{{{alpha:g}}}$ (value at right); dashed blue: the mean", fontsize=9)
    fig.supxlabel(f"{label}; bars: number of episodes", fontsize=9)
    fig.tight_layout()
    return _png(fig)
