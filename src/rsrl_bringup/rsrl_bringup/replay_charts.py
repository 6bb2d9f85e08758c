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
                   trained_at: Optional[float] = None) -> bytes:
    """Mean and CVaR_a (RiskRow dicts: pole_length, mean, cvar[i] per alpha) vs pole length."""
    plt = _pyplot()
    lengths = [r["pole_length"] for r in rows]
    fig, ax = plt.subplots(figsize=(7.0, 4.2))
    ax.plot(lengths, [r["mean"] for r in rows], "o-", color=MEAN_COLOUR, label="mean")
    for i, a in enumerate(alphas):
        ax.plot(lengths, [r["cvar"][i] for r in rows], "s--", color=TAIL_COLOURS[i % len(TAIL_COLOURS)],
                label=f"CVaR$_{{{a:g}}}$ (mean of the worst {a:.0%})")
    if trained_at is not None and not math.isnan(trained_at):
        ax.axvline(trained_at, color="grey", linestyle=":", linewidth=1)
        ax.annotate(f"trained at {trained_at:g} m", (trained_at, 0.02), xycoords=("data", "axes fraction"),
                    xytext=(3, 0), textcoords="offset points", color="grey", fontsize=8)
    ax.set_xticks(lengths)
    ax.set_xticklabels([f"{v:g}" for v in lengths])
    ax.set_xlabel("pole half length [m] (evaluation, frozen policy)")
    ax.set_ylabel("return")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8, framealpha=0.8)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return _png(fig)


def distribution_png(returns_by_length: Dict[float, List[float]], alpha: float,
                     cvar_by_length: Dict[float, float], var_by_length: Dict[float, float],
                     title: str) -> bytes:
    """One histogram per pole length, stacked on a shared return axis, the alpha-tail marked."""
    plt = _pyplot()
    lengths = sorted(returns_by_length)
    everything = np.concatenate([np.asarray(returns_by_length[v], float) for v in lengths])
    lo, hi = float(everything.min()), float(everything.max())
    if hi <= lo:
        hi = lo + 1.0
    edges = np.linspace(lo, hi, 31)
    fig, axes = plt.subplots(len(lengths), 1, sharex=True, squeeze=False,
                             figsize=(7.0, 0.9 + 0.75 * len(lengths)))
    for ax, length in zip(axes[:, 0], lengths):
        values = np.asarray(returns_by_length[length], float)
        var = var_by_length.get(length, math.nan)
        counts, _ = np.histogram(values, bins=edges)
        centres, width = (edges[:-1] + edges[1:]) / 2, edges[1] - edges[0]
        tail = centres <= var if not math.isnan(var) else np.zeros(len(centres), bool)
        ax.bar(centres[~tail], counts[~tail], width=width * 0.95, color=BODY_COLOUR)
        ax.bar(centres[tail], counts[tail], width=width * 0.95, color=TAIL_COLOURS[0])
        cv = cvar_by_length.get(length, math.nan)
        if not math.isnan(cv):
            ax.axvline(cv, color=TAIL_COLOURS[0], linewidth=1.5)
            ax.annotate(f"CVaR$_{{{alpha:g}}}$ {cv:.1f}", (cv, 0.95), xycoords=("data", "axes fraction"),
                        xytext=(4, -2), textcoords="offset points", va="top", fontsize=8,
                        color=TAIL_COLOURS[0])
        ax.axvline(float(values.mean()), color=MEAN_COLOUR, linewidth=1, linestyle="--")
        ax.set_ylabel(f"{length:g} m\nn={len(values)}", rotation=0, ha="right", va="center", fontsize=8)
        ax.set_yticks([])
        for side in ("top", "right", "left"):
            ax.spines[side].set_visible(False)
    axes[-1, 0].set_xlabel(f"return (red: the worst {alpha:.0%}, below VaR$_{{{alpha:g}}}$; "
                           f"red line CVaR$_{{{alpha:g}}}$, dashed blue the mean)")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return _png(fig)
