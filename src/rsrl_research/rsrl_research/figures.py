"""The paper's figure types as PNG (matplotlib, Agg backend): tt, ll, bb.

Each figure has a *data* function returning exactly the arrays that get plotted (tested for
shape and labels) and a *plot* function that only draws them.
  tt: per beta, mean / CVaR_0.1 / CVaR_0.9 ACROSS SEEDS of the trailing moving-average training
      return vs episode, then (after a vertical line) the same for the test episodes at the
      nominal length.
  ll: per beta, mean / CVaR_0.1 / CVaR_0.9 of the test returns POOLED over seeds vs pole length.
  bb: per chosen length, the same pooled metrics vs beta.
Only the selected lr of each beta enters (claims.select_lrs).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, List

import numpy as np

from .claims import moving_average, selected_agents

DPI = 90
COLORS = {"mean": "tab:blue", "cvar_0.1": "tab:red", "cvar_0.9": "tab:green"}
LABELS = {"mean": "mean", "cvar_0.1": "CVaR$_{0.1}$", "cvar_0.9": "CVaR$_{0.9}$"}


def _across(values: np.ndarray) -> Dict[str, np.ndarray]:
    """mean / CVaR_0.1 / CVaR_0.9 over axis 0 (seeds), for every column."""
    from rsrl_eval_node.risk_metrics import cvar

    v = np.moveaxis(values, 0, -1)
    return {"mean": v.mean(axis=-1), "cvar_0.1": np.asarray(cvar(v, 0.1)), "cvar_0.9": np.asarray(cvar(v, 0.9))}


def tt_data(group: Dict[str, Any]) -> Dict[float, Dict[str, np.ndarray]]:
    """beta -> {"episode" [N+E], "mean"/"cvar_0.1"/"cvar_0.9" [N+E], "n_train" N}."""

    spec = group["spec"]
    li = spec.test_lengths.index(spec.nominal_length)
    out = {}
    for beta in spec.betas:
        ks = selected_agents(group, beta)
        train = moving_average(group["train_returns"][ks], spec.moving_average)
        test = moving_average(group["test_returns"][ks, li], spec.moving_average)
        both = np.concatenate([train, test], axis=1)
        d = _across(both)
        d["episode"] = np.arange(1, both.shape[1] + 1)
        d["n_train"] = train.shape[1]
        out[beta] = d
    return out


def ll_data(group: Dict[str, Any]) -> Dict[float, Dict[str, np.ndarray]]:
    """beta -> {"pole_length" [L], "mean"/"cvar_0.1"/"cvar_0.9" [L]} of the pooled test returns."""

    spec = group["spec"]
    out = {}
    for beta in spec.betas:
        ks = selected_agents(group, beta)
        pooled = np.moveaxis(group["test_returns"][ks], 1, 0).reshape(len(spec.test_lengths), -1)  # [L, S*E]
        d = _across(pooled.T)
        d["pole_length"] = np.asarray(spec.test_lengths)
        out[beta] = d
    return out


def bb_data(group: Dict[str, Any]) -> Dict[float, Dict[str, np.ndarray]]:
    """length -> {"beta" [B] sorted, "mean"/"cvar_0.1"/"cvar_0.9" [B]} of the pooled test returns."""
    spec = group["spec"]
    ll = ll_data(group)
    betas = sorted(spec.betas)
    lengths = spec.bb_lengths or [spec.test_lengths[0], spec.nominal_length, spec.test_lengths[-1]]
    out = {}
    for length in lengths:
        li = spec.test_lengths.index(length)
        d = {m: np.array([ll[b][m][li] for b in betas]) for m in ("mean", "cvar_0.1", "cvar_0.9")}
        d["beta"] = np.array(betas)
        out[length] = d
    return out


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _grid(n: int, plt, w: float = 3.2, h: float = 2.6):
    cols = min(n, 4)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(w * cols, h * rows), squeeze=False, sharey=True)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    return fig, axes.ravel()


def plot_tt(group, path: Path) -> Path:
    plt = _plt()
    spec, data = group["spec"], tt_data(group)
    fig, axes = _grid(len(data), plt, w=3.6)
    for ax, (beta, d) in zip(axes, data.items()):
        ax.fill_between(d["episode"], d["cvar_0.1"], d["cvar_0.9"], color="tab:blue", alpha=0.2,
                        label="CVaR$_{0.1}$..CVaR$_{0.9}$")
        for m in ("mean", "cvar_0.1", "cvar_0.9"):
            ax.plot(d["episode"], d[m], color=COLORS[m], lw=0.9, label=LABELS[m])
        ax.axvline(d["n_train"], color="k", ls="--", lw=0.8)
        ax.set_title(f"beta={beta:g}", fontsize=9)
        ax.set_xlabel("episode (train | test at l=%g)" % spec.nominal_length, fontsize=8)
    axes[0].set_ylabel(f"return (MA {spec.moving_average}) across seeds", fontsize=8)
    axes[0].legend(fontsize=6, loc="lower right")
    fig.suptitle(f"{spec.env} {spec.algorithm}: training / testing", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def plot_ll(group, path: Path) -> Path:
    plt = _plt()
    spec, data = group["spec"], ll_data(group)
    fig, axes = _grid(len(data), plt)
    for ax, (beta, d) in zip(axes, data.items()):
        for m in ("mean", "cvar_0.1", "cvar_0.9"):
            ax.plot(d["pole_length"], d[m], "o-", color=COLORS[m], ms=3, lw=1, label=LABELS[m])
        ax.axvline(spec.nominal_length, color="k", ls=":", lw=0.8)
        ax.set_title(f"beta={beta:g}", fontsize=9)
        ax.set_xlabel("pole length l (m)", fontsize=8)
    axes[0].set_ylabel("test return (pooled seeds)", fontsize=8)
    axes[0].legend(fontsize=6)
    fig.suptitle(f"{spec.env} {spec.algorithm}: robustness vs pole length", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def plot_bb(group, path: Path) -> Path:
    plt = _plt()
    spec, data = group["spec"], bb_data(group)
    fig, axes = _grid(len(data), plt)
    for ax, (length, d) in zip(axes, data.items()):
        pos = np.arange(len(d["beta"]))
        for m in ("mean", "cvar_0.1", "cvar_0.9"):
            ax.plot(pos, d[m], "o-", color=COLORS[m], ms=3, lw=1, label=LABELS[m])
        ax.set_xticks(pos, [f"{b:g}" for b in d["beta"]], fontsize=7, rotation=45)
        ax.set_title(f"l={length:g}", fontsize=9)
        ax.set_xlabel("beta", fontsize=8)
    axes[0].set_ylabel("test return (pooled seeds)", fontsize=8)
    axes[0].legend(fontsize=6)
    fig.suptitle(f"{spec.env} {spec.algorithm}: sensitivity to beta", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def plot_group(group, directory: Path) -> List[Path]:
    """tt, ll, bb PNGs of one group in directory; returns their paths."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    name = group["spec"].name
    return [plot_tt(group, directory / f"{name}_tt.png"), plot_ll(group, directory / f"{name}_ll.png"),
            plot_bb(group, directory / f"{name}_bb.png")]
