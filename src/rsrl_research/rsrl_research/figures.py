"""The paper's three figure types for one group (one env x one algorithm) of a sweep, as PNG.

  tt  training then testing at the nominal length: per beta, the moving average of the return
      across seeds (mean with its 95 % seed-bootstrap band, and CVaR_0.1 / CVaR_0.9 across seeds
      as the paper draws them)
  ll  robustness: per beta, test return against pole length -- the seed-mean mean and seed-mean
      CVaR_0.1 (each seed's statistic averaged over seeds) with 95 % seed-bootstrap bands (what the
      claims report tests), and the pooled (Acerbi-Tasche) CVaR_0.1 / CVaR_0.9 of all seeds' episodes
  ll_authors  the same axes "as the authors' plot computes it" (authors_plot.py): conditional-mean
      "CVaR", maximum over learning rates per length and per metric. Titled and labelled as such.
  bb  sensitivity to beta at a few lengths: the project's statistics against beta (symlog axis, so
      the betas sit at their values, in order)
  cc  convergence (claim 3): the fraction of seeds whose moving-average training return has
      reached the threshold by episode n, with 95 % Wilson bands, and each beta's failure fraction
Except ll_authors (which takes every lr, as the authors' script does), only the measuring agents at
the selected lr of each beta enter (claims.select_lrs, chosen on the selection agents); each beta's
training curve spans its own budget (spec.episodes_for). Betas are drawn in increasing order. A group without raw test
returns (a folder committed before test_returns.npz was kept) has its seed-mean lines from its
table and no pooled lines, no test segment in tt and no ll_authors.
Every figure is titled with its run label (e.g. the results folder), so two runs never look alike.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, List

import numpy as np

from .authors_plot import AUTHORS_PLOT, authors_plot_table
from .claims import budget_text, claim_convergence, moving_average, own_episodes, seed_statistic, selected_agents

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
    from rsrl_eval_node.risk_metrics import percentile_bootstrap

    boot = percentile_bootstrap(lambda idx: per_seed[idx].mean(axis=1), n, n_boot=N_BOOT, seed=seed)
    return np.asarray(boot.low), np.asarray(boot.high)


def tt_data(group: Dict[str, Any]) -> Dict[float, Dict[str, np.ndarray]]:
    """beta (sorted) -> {"episode" [N+E], "mean"/"cvar_0.1"/"cvar_0.9" [N+E], "mean_low"/"mean_high", "n_train"}."""
    spec = group["spec"]
    li = spec.test_lengths.index(spec.nominal_length)
    out = {}
    for beta in sorted(spec.betas):
        ks = selected_agents(group, beta)
        train = moving_average(own_episodes(group, ks), spec.moving_average)     # beta's own budget
        raw = group.get("test_returns")
        test = (moving_average(raw[ks, li], spec.moving_average) if raw is not None
                else np.zeros((len(ks), 0)))                       # no raw test returns: training only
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
    """beta (sorted) -> per pole length [L]: pooled "mean"/"cvar_0.1"/"cvar_0.9" (Acerbi-Tasche) of
    all seeds' test returns (NaN without raw test returns), and "seed_mean"/"seed_cvar_0.1" (averages
    over seeds of each seed's statistic) with their "_low"/"_high" seed-bootstrap bands."""
    spec = group["spec"]
    L = len(spec.test_lengths)
    out = {}
    for beta in sorted(spec.betas):
        ks = selected_agents(group, beta)
        if group.get("test_returns") is not None:
            test = group["test_returns"][ks]                                     # [S, L, E]
            pooled = np.moveaxis(test, 1, 0).reshape(L, -1)                       # [L, S*E]
            d = _across(pooled.T)
        else:
            d = {m: np.full(L, np.nan) for m in STYLE}
        d["pole_length"] = np.asarray(spec.test_lengths)
        seed_stats = {m: np.stack([seed_statistic(group, ks, li, m) for li in range(L)], axis=1)  # [S, L]
                      for m in ("mean", "cvar_0.1")}
        for name, per_seed in (("seed_mean", seed_stats["mean"]), ("seed_cvar_0.1", seed_stats["cvar_0.1"])):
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
    variant = f", {spec.variant} update" if spec.algorithm == "r_ac" or spec.variant != "paper" else ""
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
            named = f"{label} across seeds" + (" (Acerbi-Tasche)" if m != "mean" else "")
            ax.plot(d["episode"], d[m], color=colour, ls=ls, lw=lw, zorder=z, label=named)
        ax.set_title(f"beta = {beta:g}")
        if len(d["episode"]) > d["n_train"]:
            ax.axvline(d["n_train"], color="k", ls="-", lw=0.8, alpha=0.6)
            ax.set_xlabel(f"episode (training | test at {spec.value_text(spec.nominal_length)})")
        else:   # a committed folder without raw test returns
            ax.set_xlabel("training episode (this folder keeps no test returns)")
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
            ax.plot(x, d[name], "o-", color=colour, lw=2, ms=4, zorder=3, label=f"seed-mean {label} + 95% CI")
        if np.all(np.isfinite(d["cvar_0.1"])):
            ax.plot(x, d["cvar_0.1"], "v--", color="darkred", lw=1, ms=4, label="pooled CVaR$_{0.1}$ (Acerbi-Tasche)")
            ax.plot(x, d["cvar_0.9"], "^:", color="tab:green", lw=1.2, ms=4, label="pooled CVaR$_{0.9}$ (Acerbi-Tasche)")
        ax.axvline(spec.nominal_length, color="k", ls=":", lw=0.8)
        ax.set_title(f"beta = {beta:g}")
        ax.set_xlabel(spec.parameter_label())
        ax.set_ylabel("test return")
        ax.yaxis.set_tick_params(labelleft=True)
        ax.grid(alpha=0.3)
    return _finish(fig, axes, _label(group, run_label) + ": robustness to " + (f"the {spec.length_name}" if spec.sweep_parameter == "pole_length"
                                                                   else spec.parameter_label()), path, plt)


def plot_bb(group, path: Path, run_label: str = "") -> Path:
    plt = _plt()
    spec = group["spec"]
    data = bb_data(group)
    fig, axes = _grid(len(data), plt)
    for ax, (length, d) in zip(axes, data.items()):
        b = d["beta"]
        for name, colour, label in (("seed_mean", "tab:blue", "mean"), ("seed_cvar_0.1", "tab:red", "CVaR$_{0.1}$")):
            ax.fill_between(b, d[name + "_low"], d[name + "_high"], color=colour, alpha=0.2, lw=0)
            ax.plot(b, d[name], "o-", color=colour, lw=2, ms=4, zorder=3, label=f"seed-mean {label} + 95% CI")
        if np.all(np.isfinite(d["cvar_0.9"])):
            ax.plot(b, d["cvar_0.9"], "^:", color="tab:green", lw=1.2, ms=4, label="pooled CVaR$_{0.9}$ (Acerbi-Tasche)")
        nonzero = np.abs(b[b != 0])
        ax.set_xscale("symlog", linthresh=float(nonzero.min()) if nonzero.size else 1.0)
        ax.set_xticks(b, [f"{v:g}" for v in b])
        ax.set_title(spec.value_text(length) + (" m" if spec.sweep_parameter == "pole_length" else ""))
        ax.set_xlabel("beta (symlog scale)")
        ax.set_ylabel("test return")
        ax.yaxis.set_tick_params(labelleft=True)
        ax.grid(alpha=0.3)
    return _finish(fig, axes, _label(group, run_label) + ": sensitivity to beta", path, plt)


def plot_ll_authors(group, path: Path, run_label: str = "") -> Path:
    """ll as the authors' plot computes it: pooled mean and conditional-mean CVaR_0.1 / CVaR_0.9,
    each the maximum over learning rates at each length (the lrs it picked are printed per point
    when the group has more than one)."""
    plt = _plt()
    spec, table = group["spec"], authors_plot_table(group)
    if table is None:
        raise ValueError(f"{spec.name}: no raw test returns, so no figure {AUTHORS_PLOT}")
    fig, axes = _grid(len(table), plt)
    x = np.asarray(spec.test_lengths)
    for ax, (beta, d) in zip(axes, table.items()):
        for m, marker in (("mean", "s-."), ("cvar_0.1", "D--"), ("cvar_0.9", "o:")):
            label, colour, _, _, z = STYLE[m]
            ax.plot(x, d[m], marker, color=colour, lw=1.6, ms=4, zorder=z, label=f"{label}, max over lrs")
            if len(spec.lrs) > 1 and m == "cvar_0.1":
                for xi, yi, lr in zip(x, d[m], d[m + "_lr"]):
                    ax.annotate(f"{lr:g}", (xi, yi), textcoords="offset points", xytext=(0, -11), ha="center",
                                fontsize=6, color=colour)
                ax.margins(y=0.1)   # room for the label under the lowest point
        ax.axvline(spec.nominal_length, color="k", ls=":", lw=0.8)
        ax.set_title(f"beta = {beta:g}")
        ax.set_xlabel(spec.parameter_label())
        ax.set_ylabel("test return (pooled over seeds)")
        ax.yaxis.set_tick_params(labelleft=True)
        ax.grid(alpha=0.3)
    note = (" (CVaR = x[x <= quantile].mean(); lr under each CVaR$_{0.1}$ point)" if len(spec.lrs) > 1
            else " (CVaR = x[x <= quantile].mean())")
    return _finish(fig, axes, _label(group, run_label) + f": robustness, {AUTHORS_PLOT}" + note, path, plt)


def cc_data(group: Dict[str, Any]) -> Dict[float, Dict[str, Any]]:
    """beta (sorted) -> {"episode", "fraction", "low", "high" [N], "failure" {estimate, low, high, ...}}."""
    return {r["beta"]: {**r["curve"], "failure": r["failure"]} for r in claim_convergence(group)["rows"]}


def plot_cc(group, path: Path, run_label: str = "") -> Path:
    """Claim 3: reached-by-episode-n curves of every beta in one panel, the failure fractions in a second."""
    plt = _plt()
    spec, data = group["spec"], cc_data(group)
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(PANEL_W * 2.2, PANEL_H + 0.9),
                                 gridspec_kw={"width_ratios": [2.2, 1]})
    colours = plt.get_cmap("coolwarm")(np.linspace(0.0, 1.0, max(len(data), 2)))
    for (beta, d), colour in zip(data.items(), colours):
        colour = "k" if beta == 0.0 else colour
        ax.fill_between(d["episode"], d["low"], d["high"], color=colour, alpha=0.15, lw=0, step="post")
        ax.step(d["episode"], d["fraction"], where="post", color=colour, lw=1.8, label=f"beta = {beta:g}")
    ax.set_xlabel("training episode n")
    ax.set_ylabel("fraction of seeds reached by n")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.set_title(f"reached the threshold {spec.threshold:g} (moving average {spec.moving_average})")
    betas = list(data)
    fail = np.array([data[b]["failure"]["estimate"] for b in betas])
    low = np.array([data[b]["failure"]["low"] for b in betas])
    high = np.array([data[b]["failure"]["high"] for b in betas])
    pos = np.arange(len(betas))
    bx.errorbar(pos, fail, yerr=[fail - low, high - fail], fmt="o", color="tab:red", capsize=3)
    bx.set_xticks(pos, [f"{b:g}" for b in betas])
    bx.set_xlabel("beta")
    bx.set_ylabel("failure fraction (never reached), 95% Wilson")
    bx.set_ylim(-0.02, 1.02)
    bx.grid(alpha=0.3)
    bx.set_title(f"seeds that never reach it in {budget_text(spec)}")
    return _finish(fig, [ax, bx], _label(group, run_label) + ": convergence (claim 3)", path, plt)


def plot_group(group, directory: Path, run_label: str = "") -> List[Path]:
    """tt, ll, ll_authors, bb, cc PNGs of one group in directory (file names carry the run label);
    returns their paths. A group with one beta (REINFORCE + baseline) has no bb: sensitivity to beta
    needs two; a group without raw test returns has no ll_authors."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    stem = f"{run_label}_{group['spec'].name}" if run_label else group["spec"].name
    many_betas, raw = len(group["spec"].betas) > 1, group.get("test_returns") is not None
    for stale in ([] if many_betas else [directory / f"{stem}_bb.png"]) + \
            ([] if raw else [directory / f"{stem}_ll_authors.png"]):
        stale.unlink(missing_ok=True)
    paths = [plot_tt(group, directory / f"{stem}_tt.png", run_label),
             plot_ll(group, directory / f"{stem}_ll.png", run_label)]
    if raw:
        paths.append(plot_ll_authors(group, directory / f"{stem}_ll_authors.png", run_label))
    if many_betas:
        paths.append(plot_bb(group, directory / f"{stem}_bb.png", run_label))
    paths.append(plot_cc(group, directory / f"{stem}_cc.png", run_label))
    return paths
