"""The paper's three figure types for one group (one env x one algorithm) of a sweep, as PNG.

  tt  training then testing at the nominal length: per beta, the moving average of the return
      across seeds (mean with its 95 % seed-bootstrap band, and CVaR_0.1 / CVaR_0.9 across seeds
      as the paper draws them)
  ll  robustness: per beta, test return against pole length -- the per-seed mean and per-seed
      CVaR_0.1 averaged over seeds with 95 % seed-bootstrap bands (what the claims report tests),
      and the pooled CVaR_0.1 / CVaR_0.9 of all seeds' episodes (what the authors plot)
  bb  sensitivity to beta at a few lengths: the same statistics against beta (symlog axis, so
      the betas sit at their values, in order)
Only the selected lr of each beta enters (claims.select_lrs). Betas are drawn in increasing order.
Every figure is titled with its run label (e.g. the results folder), so two runs never look alike.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, List

import numpy as np

from .claims import moving_average, per_seed_cvar, selected_agents

DPI = 150
PANEL_W, PANEL_H = 4.2, 3.4   # inches per panel
STYLE = {  # metric -> (label, colour, line style, width, z-order): the mean on top and thickest
    "mean": ("mean", "tab:blue", "-", 2.0, 3),
    "cvar_0.1": ("CVaR$_{0.1}$", "tab:red", "--", 1.4, 2),
    "cvar_0.9": ("CVaR$_{0.9}$", "tab:green", ":", 1.6, 2),
}
N_BOOT = 400


def _across(values: np.ndarray) -> Dict[str, np.ndarray]:
    """mean / CVaR_0.1 / CVaR_0.9 over axis 0 (seeds), for every column."""
    from rsrl_eval_node.risk_metrics import cvar

    v = np.moveaxis(values, 0, -1)
    return {"mean": v.mean(axis=-1), "cvar_0.1": np.asarray(cvar(v, 0.1)), "cvar_0.9": np.asarray(cvar(v, 0.9))}


def seed_bootstrap_band(per_seed: np.ndarray, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """95 % percentile band of the mean over seeds (axis 0), resampling seeds, for every column."""
    per_seed = np.asarray(per_seed, dtype=float)
    n = per_seed.shape[0]
    if n < 2:
        return np.full(per_seed.shape[1:], np.nan), np.full(per_seed.shape[1:], np.nan)
    idx = np.random.default_rng(seed).integers(0, n, size=(N_BOOT, n))
    means = per_seed[idx].mean(axis=1)
    return np.percentile(means, 2.5, axis=0), np.percentile(means, 97.5, axis=0)


def tt_data(group: Dict[str, Any]) -> Dict[float, Dict[str, np.ndarray]]:
    """beta (sorted) -> {"episode" [N+E], "mean"/"cvar_0.1"/"cvar_0.9" [N+E], "mean_low"/"mean_high", "n_train"}."""
    spec = group["spec"]
    li = spec.test_lengths.index(spec.nominal_length)
    out = {}
    for beta in sorted(spec.betas):
        ks = selected_agents(group, beta)
        train = moving_average(group["train_returns"][ks], spec.moving_average)
        test = moving_average(group["test_returns"][ks, li], spec.moving_average)
        both = np.concatenate([train, test], axis=1)
        d = _across(both)
        d["mean_low"], d["mean_high"] = seed_bootstrap_band(both)
        # The test segment's first window - 1 points average fewer than `window` episodes (one at
        # its start): across seeds they spike (a CVaR of single episodes). Left out of the plot.
        n_train, short = train.shape[1], min(spec.moving_average, test.shape[1]) - 1
        for key, value in d.items():
            d[key] = value.astype(float)
            d[key][n_train:n_train + short] = np.nan
        d["episode"] = np.arange(1, both.shape[1] + 1)
        d["n_train"] = n_train
        out[beta] = d
    return out


def ll_data(group: Dict[str, Any]) -> Dict[float, Dict[str, np.ndarray]]:
    """beta (sorted) -> per pole length [L]: pooled "mean"/"cvar_0.1"/"cvar_0.9" of all seeds' test
    returns, and "seed_mean"/"seed_cvar_0.1" (averages over seeds of each seed's statistic) with
    their "_low"/"_high" seed-bootstrap bands."""
    spec = group["spec"]
    out = {}
    for beta in sorted(spec.betas):
        ks = selected_agents(group, beta)
        test = group["test_returns"][ks]                                     # [S, L, E]
        pooled = np.moveaxis(test, 1, 0).reshape(len(spec.test_lengths), -1)  # [L, S*E]
        d = _across(pooled.T)
        d["pole_length"] = np.asarray(spec.test_lengths)
        for name, per_seed in (("seed_mean", test.mean(axis=2)), ("seed_cvar_0.1", per_seed_cvar(test, 0.1))):
            d[name] = per_seed.mean(axis=0)
            d[name + "_low"], d[name + "_high"] = seed_bootstrap_band(per_seed)
        out[beta] = d
    return out


def bb_data(group: Dict[str, Any]) -> Dict[float, Dict[str, np.ndarray]]:
    """length -> {"beta" [B] sorted, and every key of ll_data at that length [B]}."""
    spec = group["spec"]
    ll = ll_data(group)
    betas = sorted(spec.betas)
    lengths = spec.bb_lengths or [spec.test_lengths[0], spec.nominal_length, spec.test_lengths[-1]]
    out = {}
    for length in lengths:
        li = spec.test_lengths.index(length)
        keys = [k for k in ll[betas[0]] if k != "pole_length"]
        d = {k: np.array([ll[b][k][li] for b in betas]) for k in keys}
        d["beta"] = np.array(betas)
        out[length] = d
    return out


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update({"font.size": 10, "axes.titlesize": 11, "axes.labelsize": 10,
                         "legend.fontsize": 9, "xtick.labelsize": 9, "ytick.labelsize": 9})
    return plt


def _grid(n: int, plt):
    cols = min(n, 4)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(PANEL_W * cols, PANEL_H * rows + 0.9), squeeze=False,
                             sharey=True)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    return fig, axes.ravel()[:n]


def _finish(fig, axes, title: str, path: Path, plt) -> Path:
    """Title and one legend under the panels, laid out for the figure's width: a one-panel figure
    (e.g. REINFORCE + baseline, one beta) wraps both instead of cutting them at its edges."""
    import textwrap

    handles, labels = axes[0].get_legend_handles_labels()
    width, height = fig.get_size_inches()
    ncol = max(1, min(len(labels), 5, int(width // 2.9)))
    legend_rows = -(-len(labels) // ncol)
    title_lines = textwrap.wrap(title, max(30, int(width * 8.5)))
    extra = 0.28 * (legend_rows - 1) + 0.25 * (len(title_lines) - 1)
    fig.set_size_inches(width, height + extra)
    fig.suptitle("\n".join(title_lines))
    fig.legend(handles, labels, loc="lower center", ncol=ncol, frameon=False)
    fig.tight_layout(rect=(0, (0.22 * legend_rows + 0.2) / (height + extra), 1, 1))
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def _label(group, run_label: str) -> str:
    spec = group["spec"]
    variant = f", {spec.variant} update" if spec.algorithm == "r_ac" else ""
    rule = ", stop rule on" if getattr(spec, "cut_lr", -1) >= 0 else ""
    return f"{run_label}: {spec.env} {spec.algorithm}{variant}{rule} ({spec.seeds} seeds)"


def plot_tt(group, path: Path, run_label: str = "") -> Path:
    plt = _plt()
    spec, data = group["spec"], tt_data(group)
    fig, axes = _grid(len(data), plt)
    for ax, (beta, d) in zip(axes, data.items()):
        ax.fill_between(d["episode"], d["mean_low"], d["mean_high"], color="tab:blue", alpha=0.25,
                        lw=0, label="mean, 95% CI (seeds)")
        for m, (label, colour, ls, lw, z) in STYLE.items():
            ax.plot(d["episode"], d[m], color=colour, ls=ls, lw=lw, zorder=z, label=f"{label} across seeds")
        ax.axvline(d["n_train"], color="k", ls="-", lw=0.8, alpha=0.6)
        ax.set_title(f"beta = {beta:g}")
        ax.set_xlabel(f"episode (training | test at l = {spec.nominal_length:g})")
        ax.set_ylabel(f"return, moving average {spec.moving_average}")
        ax.yaxis.set_tick_params(labelleft=True)
        ax.grid(alpha=0.3)
    return _finish(fig, axes, _label(group, run_label) + ": training and testing", path, plt)


def plot_ll(group, path: Path, run_label: str = "") -> Path:
    plt = _plt()
    spec, data = group["spec"], ll_data(group)
    fig, axes = _grid(len(data), plt)
    for ax, (beta, d) in zip(axes, data.items()):
        x = d["pole_length"]
        for name, colour, label in (("seed_mean", "tab:blue", "mean"), ("seed_cvar_0.1", "tab:red", "CVaR$_{0.1}$")):
            ax.fill_between(x, d[name + "_low"], d[name + "_high"], color=colour, alpha=0.2, lw=0)
            ax.plot(x, d[name], "o-", color=colour, lw=2, ms=4, zorder=3, label=f"per-seed {label}, seed mean + 95% CI")
        ax.plot(x, d["cvar_0.1"], "v--", color="darkred", lw=1, ms=4, label="pooled CVaR$_{0.1}$ (authors' plot)")
        ax.plot(x, d["cvar_0.9"], "^:", color="tab:green", lw=1.2, ms=4, label="pooled CVaR$_{0.9}$")
        ax.axvline(spec.nominal_length, color="k", ls=":", lw=0.8)
        ax.set_title(f"beta = {beta:g}")
        ax.set_xlabel("pole length l [m]")
        ax.set_ylabel("test return")
        ax.yaxis.set_tick_params(labelleft=True)
        ax.grid(alpha=0.3)
    return _finish(fig, axes, _label(group, run_label) + ": robustness to the pole length", path, plt)


def plot_bb(group, path: Path, run_label: str = "") -> Path:
    plt = _plt()
    data = bb_data(group)
    fig, axes = _grid(len(data), plt)
    for ax, (length, d) in zip(axes, data.items()):
        b = d["beta"]
        for name, colour, label in (("seed_mean", "tab:blue", "mean"), ("seed_cvar_0.1", "tab:red", "CVaR$_{0.1}$")):
            ax.fill_between(b, d[name + "_low"], d[name + "_high"], color=colour, alpha=0.2, lw=0)
            ax.plot(b, d[name], "o-", color=colour, lw=2, ms=4, zorder=3, label=f"per-seed {label}, seed mean + 95% CI")
        ax.plot(b, d["cvar_0.9"], "^:", color="tab:green", lw=1.2, ms=4, label="pooled CVaR$_{0.9}$")
        nonzero = np.abs(b[b != 0])
        ax.set_xscale("symlog", linthresh=float(nonzero.min()) if nonzero.size else 1.0)
        ax.set_xticks(b, [f"{v:g}" for v in b])
        ax.set_title(f"l = {length:g} m")
        ax.set_xlabel("beta (symlog scale)")
        ax.set_ylabel("test return")
        ax.yaxis.set_tick_params(labelleft=True)
        ax.grid(alpha=0.3)
    return _finish(fig, axes, _label(group, run_label) + ": sensitivity to beta", path, plt)


def plot_group(group, directory: Path, run_label: str = "") -> List[Path]:
    """tt, ll, bb PNGs of one group in directory (file names carry the run label); returns their paths.
    A group with one beta (REINFORCE + baseline) has no bb: sensitivity to beta needs two."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    stem = f"{run_label}_{group['spec'].name}" if run_label else group["spec"].name
    for stale in ([] if len(group["spec"].betas) > 1 else [directory / f"{stem}_bb.png"]):
        stale.unlink(missing_ok=True)
    paths = [plot_tt(group, directory / f"{stem}_tt.png", run_label),
             plot_ll(group, directory / f"{stem}_ll.png", run_label)]
    if len(group["spec"].betas) > 1:
        paths.append(plot_bb(group, directory / f"{stem}_bb.png", run_label))
    return paths
