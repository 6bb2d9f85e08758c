"""Results of a sweep: learning-rate selection, the tidy table, the per-claim Markdown report.

Input is what engine.run_group returns (or load_group / run_data.load_run read back): the group's
spec, agent rows, train returns [K, N] and test returns [K, L, E] (None for a results folder
committed without them: then the per-seed statistics come from its table.csv).

Every number of the report names its statistic:
  seed-mean X   the mean over seeds of each seed's X over its own test episodes; CIs are percentile
                bootstraps across SEEDS, so they say how much the result moves with the training seed
  pooled X      X of all seeds' test episodes together (Acerbi-Tasche CVaR), CI resampling seeds
  as the authors' plot computes it   their plot script's numbers (authors_plot.py): a conditional
                mean for "CVaR", the maximum over learning rates taken per length and per metric
Verdicts rest on the seed-mean statistics with Holm's correction across the items of a claim
(inference.py); the pooled and the authors'-plot numbers stand beside them.
"""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence

import numpy as np

from rsrl_common import markdown
from rsrl_eval_node.risk_metrics import bootstrap_ci, percentile_bootstrap

from . import inference
from .authors_plot import AUTHORS_FIGURE, AUTHORS_PLOT, authors_plot_table, authors_training_curves, first_crossing

# moving_average and episodes_to_threshold are used here and imported from here by compare.py and figures.py
from .survival import episodes_to_threshold, failure_fraction, moving_average, reached_by_curve  # noqa: F401

ALPHAS = (0.1, 0.9)
TABLE_COLUMNS = ["env", "algorithm", "beta", "lr", "seed_index", "seed", "agent", "selected",
                 "pole_length", "n", "mean", "std", "var_0.1", "var_0.9", "cvar_0.1", "cvar_0.9",
                 "cvar_cond_mean_0.1", "cvar_cond_mean_0.9", "entropic_risk_beta", "train_last_avg"]
# a table with a group swept over another physical parameter than the pole length (GroupSpec.
# sweep_parameter) has two more columns: the parameter's name and its value (pole_length is then
# empty in that group's rows). A table of length sweeps only keeps TABLE_COLUMNS, as before.
PARAMETER_COLUMNS = ["parameter", "value"]


def row_value(row: Dict[str, Any]) -> float:
    """The swept parameter's value of a table row (its `value`, else its `pole_length`)."""
    value = row.get("value")
    return float(row["pole_length"] if value is None or value == "" else value)



def load_group(group_dir: Path) -> Dict[str, Any]:
    """The finished group in group_dir (spec.json, train_returns.npz, test_returns.npz, timings)."""
    from .engine import GroupSpec

    group_dir = Path(group_dir)
    spec = GroupSpec(**json.loads((group_dir / "spec.json").read_text()))
    with np.load(group_dir / "train_returns.npz") as z:
        train, lengths = z["returns"], z["lengths"]
    with np.load(group_dir / "test_returns.npz") as z:
        test = z["returns"]
    tt = json.loads((group_dir / "train_timing.json").read_text())
    te = json.loads((group_dir / "test_timing.json").read_text())
    return {"spec": spec, "agents": spec.agents(), "selection_agents": spec.selection_agents(),
            "train_returns": train, "train_lengths": lengths,
            "test_returns": test, "train_seconds": tt["train_seconds"],
            "train_agent_steps": tt["train_agent_steps"], "test_seconds": te["test_seconds"]}


# ------------------------------------------------------------------ selection
def episodes_trained(train: np.ndarray) -> np.ndarray:
    """[K] each agent's training episodes: its returns are NaN after its own budget."""
    return np.isfinite(np.asarray(train, dtype=float)).sum(axis=1)


def own_episodes(group: Dict[str, Any], ks: Sequence[int]) -> np.ndarray:
    """train returns [len(ks), n] of agents ks (one beta: one budget) over their own n episodes."""
    train = group["train_returns"][list(ks)]
    n = int(episodes_trained(train).max()) if len(ks) else 0
    return train[:, :n]


def last_window_average(train: np.ndarray, window: int) -> np.ndarray:
    """[K] average training return over each agent's own last `window` episodes (an agent with a
    shorter budget than the array's is NaN-padded: its window ends at its last episode)."""
    train = np.asarray(train, dtype=float)
    n = episodes_trained(train)
    if train.shape[1] == 0 or bool((n == train.shape[1]).all()):
        return train[:, -min(window, train.shape[1]):].mean(axis=1)
    w = np.minimum(int(window), n)
    i = np.arange(train.shape[1])[None, :]
    inside = (i >= (n - w)[:, None]) & (i < n[:, None])
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(inside, np.nan_to_num(train), 0.0).sum(axis=1) / np.where(w > 0, w, np.nan)


def measuring_rows(group: Dict[str, Any]) -> List[Dict[str, Any]]:
    return list(group["agents"])


def selecting_rows(group: Dict[str, Any]) -> List[Dict[str, Any]]:
    """The agents that choose the lrs: the selection agents, or (none: selection_seeds 0, a folder
    from before they existed) the measuring agents themselves."""
    return list(group.get("selection_agents") or []) or measuring_rows(group)


def lr_scores(group: Dict[str, Any], rows: Sequence[Dict[str, Any]]) -> Dict[float, Dict[float, float]]:
    """beta -> lr -> mean over the rows' seeds of their last-window training average."""
    spec = group["spec"]
    score = last_window_average(group["train_returns"], spec.selection_window)
    return {beta: {lr: float(np.mean(score[[r["agent"] for r in rows if r["beta"] == beta and r["lr"] == lr]]))
                   for lr in spec.lrs} for beta in spec.betas}


def _best(scores: Dict[float, float]) -> float:
    """The lr with the highest score; ties -> smaller lr."""
    best_lr: Optional[float] = None
    best_score = -math.inf
    for lr in sorted(scores):
        if best_lr is None or scores[lr] > best_score + 1e-12:
            best_lr, best_score = lr, scores[lr]
    assert best_lr is not None, "a group with no lr"
    return best_lr


def select_lrs(group: Dict[str, Any]) -> Dict[float, float]:
    """beta -> selected lr: highest mean over the selection agents' seeds (selecting_rows) of the
    last-window training average; ties -> smaller lr. Every claim, table flag and figure uses it."""
    return {beta: _best(s) for beta, s in lr_scores(group, selecting_rows(group)).items()}


def selection_summary(group: Dict[str, Any]) -> Dict[float, Dict[str, Any]]:
    """beta -> {"lr", "scores"} chosen on the selection agents (used) and {"measuring_lr",
    "measuring_scores"}: what the measuring agents alone would have chosen; "disjoint": whether
    the two sets of agents differ (False: selection_seeds 0, the lr was chosen on the measuring seeds)."""
    chosen, own = lr_scores(group, selecting_rows(group)), lr_scores(group, measuring_rows(group))
    disjoint = bool(group.get("selection_agents"))
    return {beta: {"lr": _best(chosen[beta]), "scores": chosen[beta], "measuring_lr": _best(own[beta]),
                   "measuring_scores": own[beta], "disjoint": disjoint} for beta in group["spec"].betas}


def agents_at(group: Dict[str, Any], beta: float, lr: float) -> List[int]:
    """Agent indices (ordered by seed index) of (beta, lr)."""
    rows = [r for r in group["agents"] if r["beta"] == beta and r["lr"] == lr]
    return [r["agent"] for r in sorted(rows, key=lambda r: r["seed_index"])]


def selected_agents(group: Dict[str, Any], beta: float) -> List[int]:
    """Agent indices (ordered by seed index) of beta at its selected lr."""
    lr = select_lrs(group)[beta]
    rows = [r for r in group["agents"] if r["beta"] == beta and r["lr"] == lr]
    return [r["agent"] for r in sorted(rows, key=lambda r: r["seed_index"])]


# ------------------------------------------------------------------ tidy table
def tidy_rows(group: Dict[str, Any]) -> List[Dict[str, Any]]:
    """One row per agent x test length with every metric (see TABLE_COLUMNS)."""
    from rsrl_eval_node.risk_metrics import entropic_risk, risk_summary

    spec, rows, test = group["spec"], group["agents"], group["test_returns"]
    chosen = select_lrs(group)
    if test is None:   # a committed folder without raw test returns: its table is the data
        return [{**group["seed_table"][(r["agent"], length)], "selected": int(chosen[r["beta"]] == r["lr"])}
                for length in spec.test_lengths for r in rows]
    last = last_window_average(group["train_returns"][:spec.K], spec.selection_window)
    out = []
    for li, length in enumerate(spec.test_lengths):
        summ = risk_summary(test[:, li], ALPHAS)  # vectorised over agents
        for r in rows:
            k = r["agent"]
            out.append({
                "env": spec.env, "algorithm": spec.algorithm, "beta": r["beta"], "lr": r["lr"],
                "seed_index": r["seed_index"], "seed": r["seed"], "agent": k,
                "selected": int(chosen[r["beta"]] == r["lr"]),
                "pole_length": length if spec.sweep_parameter == "pole_length" else "",
                "n": summ.n, "mean": float(summ.mean[k]), "std": float(summ.std[k]),
                "var_0.1": float(summ.value_at_risk[k, 0]), "var_0.9": float(summ.value_at_risk[k, 1]),
                "cvar_0.1": float(summ.cvar[k, 0]), "cvar_0.9": float(summ.cvar[k, 1]),
                "cvar_cond_mean_0.1": float(summ.cvar_conditional_mean[k, 0]),
                "cvar_cond_mean_0.9": float(summ.cvar_conditional_mean[k, 1]),
                "entropic_risk_beta": float(entropic_risk(test[k, li], r["beta"])),
                "train_last_avg": float(last[k]),
                **({} if spec.sweep_parameter == "pole_length" else
                   {"parameter": spec.sweep_parameter, "value": length}),
            })
    return out


def write_table(rows: Sequence[Dict[str, Any]], path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        swept = any(r.get("parameter") not in (None, "", "pole_length") for r in rows)
        w = csv.DictWriter(f, fieldnames=TABLE_COLUMNS + (PARAMETER_COLUMNS if swept else []))
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})


def write_curves(groups: Sequence[Dict[str, Any]], path: Path) -> None:
    """Per agent per episode training returns (+ agent metadata), compactly (int16 if integral).

    Every training agent: the measuring agents, then the selection agents ({name}/role says which);
    {name}/episodes is each agent's own number of episodes (after it the int16 array holds 0, the
    float one NaN; run_data.load_run puts the NaN back)."""
    arrays: Dict[str, Any] = {}
    for g in groups:
        name = g["spec"].name
        tr = np.asarray(g["train_returns"], dtype=float)
        rows = list(g["agents"]) + list(g.get("selection_agents") or [])
        episodes = episodes_trained(tr)
        real = np.isfinite(tr)
        integral = bool(np.all(tr[real] == np.round(tr[real])) and (not real.any() or np.abs(tr[real]).max() < 32767))
        arrays[f"{name}/train_returns"] = np.where(real, tr, 0).astype(np.int16) if integral else tr.astype(np.float32)
        arrays[f"{name}/episodes"] = episodes.astype(np.int32)
        arrays[f"{name}/role"] = np.array([r.get("role", "measure") for r in rows])
        arrays[f"{name}/beta"] = np.array([r["beta"] for r in rows])
        arrays[f"{name}/lr"] = np.array([r["lr"] for r in rows])
        arrays[f"{name}/seed"] = np.array([r["seed"] for r in rows])
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **arrays)


# ------------------------------------------------------------------ statistics of the test returns
SEED_MEAN, POOLED = "seed-mean", "pooled (Acerbi-Tasche)"


def _ci(values: np.ndarray, seed: int = 0) -> Dict[str, float]:
    """Seed-mean of `values` (one per seed) with its 95 % seed-bootstrap CI."""
    values = np.asarray(values, dtype=float)
    if values.size < 2:
        v = float(values.mean()) if values.size else float("nan")
        return {"estimate": v, "low": float("nan"), "high": float("nan"), "n": int(values.size)}
    ci = bootstrap_ci(values, "mean", n_boot=4000, seed=seed)
    return {"estimate": float(ci.estimate), "low": float(ci.low), "high": float(ci.high), "n": int(values.size)}


def _fmt_ci(c: Optional[Dict[str, float]], digits: int = 1) -> str:
    if c is None:
        return "n/a"
    if math.isnan(c["estimate"]):
        return "-"
    if math.isnan(c["low"]):
        return f"{c['estimate']:.{digits}f} (n={c['n']}, no CI)"
    return f"{c['estimate']:.{digits}f} [{c['low']:.{digits}f}, {c['high']:.{digits}f}]"


def _fmt_p(p: float) -> str:
    return "-" if p is None or math.isnan(p) else (f"{p:.3f}" if p >= 0.001 else "<0.001")


def per_seed_cvar(test: np.ndarray, alpha: float) -> np.ndarray:
    from rsrl_eval_node.risk_metrics import cvar

    return np.asarray(cvar(test, alpha))


def has_test_returns(group: Dict[str, Any]) -> bool:
    return group.get("test_returns") is not None


def seed_statistic(group: Dict[str, Any], agents: Sequence[int], li: int, name: str) -> np.ndarray:
    """[len(agents)] each agent's `name` ("mean", "cvar_0.1", "cvar_0.9") over its own test episodes
    at length index li: computed from the raw test returns, or read from the committed table."""
    test = group.get("test_returns")
    if test is not None:
        x = test[list(agents), li]
        return x.mean(axis=-1) if name == "mean" else per_seed_cvar(x, float(name.split("_")[1]))
    length = group["spec"].test_lengths[li]
    return np.array([float(group["seed_table"][(k, length)][name]) for k in agents])


def _pooled_cvar_from_counts(values: np.ndarray, counts: np.ndarray, alpha: float) -> np.ndarray:
    """Acerbi-Tasche CVaR_alpha of samples given as counts [..., V] of sorted distinct values [V]."""
    n = counts.sum(axis=-1, keepdims=True)
    mass = alpha * n
    before = np.cumsum(counts, axis=-1) - counts
    weight = np.clip(mass - before, 0.0, counts)
    return (weight * values).sum(axis=-1) / mass[..., 0]


def pooled_cvar_difference(test_a: np.ndarray, test_b: Optional[np.ndarray], alpha: float = 0.1,
                           seed: int = 0, n_boot: int = 2000) -> Dict[str, float]:
    """Pooled CVaR_alpha of test_a [S, E] (minus that of test_b, paired by seed index, if given), with
    a 95 % CI and p-value that resample seeds (each drawn seed brings all its episodes). Exact
    Acerbi-Tasche on every resample, computed on counts of the distinct returns (fast for the
    integer returns of CartPole / Acrobot, right for any)."""
    samples = [test_a] if test_b is None else [test_a[:min(len(test_a), len(test_b))],
                                                 test_b[:min(len(test_a), len(test_b))]]
    values = np.unique(np.concatenate([x.ravel() for x in samples]))
    counts = [np.stack([np.bincount(np.searchsorted(values, row), minlength=values.size) for row in x]).astype(float)
              for x in samples]                                                        # [S, V] each
    S = counts[0].shape[0]

    def resampled(idx: np.ndarray) -> np.ndarray:                   # one index array: paired by seed
        w = np.zeros(idx.shape)
        np.add.at(w, (np.arange(idx.shape[0])[:, None], idx), 1.0)                     # seed multiplicities
        boots = [_pooled_cvar_from_counts(values, w @ c, alpha) for c in counts]
        return boots[0] - (boots[1] if test_b is not None else 0.0)

    est = [float(_pooled_cvar_from_counts(values, c.sum(axis=0), alpha)) for c in counts]
    estimate = est[0] - (est[1] if test_b is not None else 0.0)
    boot = percentile_bootstrap(resampled, S, n_boot=n_boot, seed=seed)
    b = boot.distribution
    low, high = (boot.low, boot.high) if S > 1 else (float("nan"), float("nan"))
    return {"estimate": estimate, "low": float(low), "high": float(high), "n": S,
            "p": inference.bootstrap_p_value(b) if (test_b is not None and S > 1) else float("nan")}


def _lengths(ls) -> str:
    return ", ".join(f"{v:g}" for v in ls)


# ------------------------------------------------------------------ claim 1
def claim_robustness(group: Dict[str, Any], lengths: Optional[Sequence[float]] = None,
                     betas: Optional[Sequence[float]] = None) -> Dict[str, Any]:
    """Claim 1: risk aversion (beta < 0) keeps CVaR_0.1 up at the extreme test lengths vs beta = 0.

    One item per (extreme length, beta < 0). Verdict: the paired difference of the seed-mean
    CVaR_0.1, Holm-corrected over the items. Beside it: the pooled CVaR_0.1 (Acerbi-Tasche, its own
    Holm family) and CVaR_0.1 as the authors' plot computes it (no test: their plot has none).
    lengths / betas: other items of the same comparison (claim_nominal: the nominal length, every
    beta != 0)."""
    spec = group["spec"]
    if betas is None:
        betas = [b for b in spec.betas if b < 0]
    if 0.0 not in spec.betas or not betas:
        return {"measured": False, "why": f"{spec.name} has no beta = 0 and beta < 0 pair"}
    chosen = select_lrs(group)
    base = selected_agents(group, 0.0)
    authors = authors_plot_table(group)
    rows_out: List[Dict[str, Any]] = []
    for length in lengths or spec.extreme_lengths or [spec.test_lengths[0], spec.test_lengths[-1]]:
        li = spec.test_lengths.index(length)
        c0 = seed_statistic(group, base, li, "cvar_0.1")
        for beta in sorted(betas):
            ks = selected_agents(group, beta)
            n = min(len(ks), len(base))
            cb = seed_statistic(group, ks, li, "cvar_0.1")
            lr = chosen[beta]
            c0_same = seed_statistic(group, agents_at(group, 0.0, lr), li, "cvar_0.1")
            row: Dict[str, Any] = {
                "pole_length": length, "beta": beta, "lr": lr, "cvar_beta": _ci(cb), "cvar_zero": _ci(c0),
                "diff": inference.mean_difference(cb[:n] - c0[:n]), "diff_same_lr": _ci(cb - c0_same),
                "pooled_beta": None, "pooled_zero": None, "pooled_diff": None, "authors": None}
            if has_test_returns(group):
                test = group["test_returns"]
                row["pooled_beta"] = pooled_cvar_difference(test[ks, li], None)
                row["pooled_zero"] = pooled_cvar_difference(test[base, li], None)
                row["pooled_diff"] = pooled_cvar_difference(test[ks, li], test[base, li])
            if authors is not None:
                row["authors"] = {"beta": float(authors[beta]["cvar_0.1"][li]),
                                  "beta_lr": float(authors[beta]["cvar_0.1_lr"][li]),
                                  "zero": float(authors[0.0]["cvar_0.1"][li]),
                                  "zero_lr": float(authors[0.0]["cvar_0.1_lr"][li])}
            rows_out.append(row)
    p_holm = inference.holm([r["diff"]["p"] for r in rows_out])
    pooled_holm = (inference.holm([r["pooled_diff"]["p"] for r in rows_out]) if has_test_returns(group)
                   else [float("nan")] * len(rows_out))
    for r, ph, pp in zip(rows_out, p_holm, pooled_holm):
        r["p_holm"] = float(ph)
        r["verdict"] = inference.verdict_word(r["diff"], r["p_holm"])
        r["supported"], r["contradicted"] = r["verdict"] == "supported", r["verdict"] == "contradicted"
        r["pooled_p_holm"] = float(pp)
        r["pooled_verdict"] = (inference.verdict_word(r["pooled_diff"], r["pooled_p_holm"])
                               if r["pooled_diff"] is not None else "n/a")
        if r["authors"] is not None:
            d = r["authors"]["beta"] - r["authors"]["zero"]
            r["authors"]["diff"] = d
            r["authors"]["verdict"] = "higher" if d > 1e-9 else "lower" if d < -1e-9 else "equal"
    # rows' "pole_length" is the swept parameter's value (spec.sweep_parameter); "symbol" names it
    return {"measured": True, "rows": rows_out, "symbol": spec.parameter_symbol}


def _where(rows: Sequence[Dict[str, Any]], sym: str = "l") -> str:
    """'l = 0.2 (beta -0.1, -0.01), l = 0.8 (beta -0.1)'."""
    by: Dict[float, List[str]] = {}
    for r in rows:
        by.setdefault(r["pole_length"], []).append(f"{r['beta']:g}")
    return ", ".join(f"{sym} = {length:g} (beta {', '.join(b)})" for length, b in by.items())


def verdict_robustness(c: Dict[str, Any]) -> str:
    """One sentence naming its statistic, its correction and the lengths where it holds."""
    if not c["measured"]:
        return "not measured"
    rows = c["rows"]
    sym = c.get("symbol", "l")
    what = "length" if sym == "l" else "value"
    n = len(rows)
    lengths = sorted({r["pole_length"] for r in rows})
    how = f"seed-mean CVaR_0.1, paired by seed, Holm over {n} ({what}, beta) item{'s' if n != 1 else ''}"
    sup = [r for r in rows if r["supported"]]
    con = [r for r in rows if r["contradicted"]]
    worse = f"; LOWER at {_where(con, sym)}" if con else ""
    if len(sup) == n:
        return f"SUPPORTED ({how}) at every extreme {what} tested ({sym} = {_lengths(lengths)}) and every beta < 0"
    if sup:
        return f"PARTLY supported ({how}): higher at {_where(sup, sym)}{worse}; not at the other items"
    if con:
        return f"CONTRADICTED ({how}): lower at {_where(con, sym)}; higher at none of {sym} = {_lengths(lengths)}"
    return f"NOT SUPPORTED ({how}): no significant difference at {sym} = {_lengths(lengths)}"


def verdict_robustness_pooled(c: Dict[str, Any]) -> str:
    if not c["measured"]:
        return "not measured"
    rows = c["rows"]
    sym = c.get("symbol", "l")
    if any(r["pooled_diff"] is None for r in rows):
        return ("not computable from this folder's data (pooled statistics need the raw test returns, "
                "test_returns.npz, which this run did not keep)")
    sup = [r for r in rows if r["pooled_verdict"] == "supported"]
    con = [r for r in rows if r["pooled_verdict"] == "contradicted"]
    how = f"pooled CVaR_0.1 (Acerbi-Tasche), seeds resampled, Holm over {len(rows)} items"
    parts = ([f"higher at {_where(sup, sym)}"] if sup else []) + ([f"lower at {_where(con, sym)}"] if con else [])
    return f"{how}: " + ("; ".join(parts) if parts else
                         f"no significant difference at {sym} = {_lengths(sorted({r['pole_length'] for r in rows}))}")


def verdict_robustness_authors(c: Dict[str, Any]) -> str:
    if not c["measured"]:
        return "not measured"
    rows = c["rows"]
    sym = c.get("symbol", "l")
    what = "length" if sym == "l" else "value"
    if any(r["authors"] is None for r in rows):
        return f"not computable from this folder's data ({AUTHORS_PLOT} needs the raw test returns)"
    higher = [r for r in rows if r["authors"]["verdict"] == "higher"]
    lower = [r for r in rows if r["authors"]["verdict"] == "lower"]
    parts = ([f"higher at {_where(higher, sym)}"] if higher else []) + ([f"lower at {_where(lower, sym)}"] if lower else [])
    return (f"CVaR_0.1 {AUTHORS_PLOT} (pooled conditional mean, max over lrs per {what}; no test): "
            + ("; ".join(parts) if parts else "equal at every item"))


# ------------------------------------------------------------------ claim 4
def claim_nominal(group: Dict[str, Any]) -> Dict[str, Any]:
    """Claim 4, the paper's training-and-testing figures: at the nominal length the risk-sensitive
    betas (either sign) give policies whose test returns vary less across runs, "as indicated by
    the CVaR_0.1 and CVaR_0.9 values", while "the mean value performance is not significantly
    different". Items: the seed-mean CVaR_0.1 difference of every beta != 0 against beta = 0 at the
    nominal length (claim_robustness's statistic, Holm over these items); beside it the seed-mean
    mean difference (the paper expects none) and the CVaR_0.1 as the authors' plot computes it."""
    spec = group["spec"]
    c = claim_robustness(group, [spec.nominal_length], [b for b in spec.betas if b != 0])
    if not c["measured"]:
        return {"measured": False, "why": f"{spec.name} has no beta = 0 and beta != 0 pair"}
    li = spec.test_lengths.index(spec.nominal_length)
    m0 = seed_statistic(group, selected_agents(group, 0.0), li, "mean")
    for r in c["rows"]:
        mb = seed_statistic(group, selected_agents(group, r["beta"]), li, "mean")
        n = min(len(mb), len(m0))
        r["mean_diff"] = inference.mean_difference(mb[:n] - m0[:n])
    c["nominal_text"] = spec.value_text(spec.nominal_length)
    return c


def verdict_nominal(c: Dict[str, Any]) -> str:
    if not c["measured"]:
        return "not measured"
    rows = c["rows"]
    how = (f"seed-mean CVaR_0.1 at {c['nominal_text']}, paired by seed, Holm over {len(rows)} "
           f"beta{'s' if len(rows) != 1 else ''}")
    sup = [f"{r['beta']:g}" for r in rows if r["supported"]]
    con = [f"{r['beta']:g}" for r in rows if r["contradicted"]]
    head = ("SUPPORTED" if len(sup) == len(rows) else "PARTLY supported" if sup else
            "CONTRADICTED" if con else "NOT SUPPORTED")
    parts = ([f"higher at beta {', '.join(sup)}"] if sup else []) + ([f"LOWER at beta {', '.join(con)}"] if con else [])
    return f"{head} ({how}): " + ("; ".join(parts) if parts else "no significant difference at any beta")


# ------------------------------------------------------------------ claim 3
def claim_convergence(group: Dict[str, Any]) -> Dict[str, Any]:
    """Claim 3: do the risk-sensitive betas reach spec.threshold (moving-average training return)
    sooner than beta = 0? Two items per beta != 0, never mixed: the failure fraction (seeds that
    never reach it; paired by seed index) and, among the seeds that reach it, the median episode
    (unpaired: different seeds reach). Holm over all items of the group."""
    spec = group["spec"]
    chosen = select_lrs(group)
    # each beta's row over its own budget (spec.episodes_for): a seed that never reaches the
    # threshold in it is censored at its budget + 1; the comparisons with beta = 0 over the shorter one
    budget = {beta: spec.episodes_for(beta) for beta in spec.betas}

    def first(ks, beta):
        return episodes_to_threshold(group["train_returns"][list(ks)][:, :budget[beta]], spec.threshold,
                                     spec.moving_average)

    base = selected_agents(group, 0.0) if 0.0 in spec.betas else None
    e0 = first(base, 0.0) if base else None
    figure = authors_training_curves(group)
    rows: List[Dict[str, Any]] = []
    for beta in sorted(spec.betas):
        ks = selected_agents(group, beta)
        N = budget[beta]
        e = first(ks, beta)
        reached = e[e <= N]
        row: Dict[str, Any] = {"beta": beta, "lr": chosen[beta], "first": e, "seeds": len(ks), "budget": N,
                               "failure": failure_fraction(e, N), "never": int((e > N).sum()),
                               "median_reached": float(np.median(reached)) if reached.size else float("nan"),
                               "reached": int(reached.size), "curve": reached_by_curve(e, N)}
        if e0 is not None and beta != 0.0:
            # compared over the budget both betas had (OAC's longer budget is drawn, not compared):
            # a seed that reaches the threshold only after it counts as never, for either beta
            H = min(N, budget[0.0])
            e_h, e0_h = np.minimum(e, H + 1), np.minimum(e0, H + 1)
            reached_h = e_h[e_h <= H]
            n = min(len(e_h), len(e0_h))
            row["horizon"] = H
            row["failure_diff"] = inference.mean_difference((e_h[:n] > H).astype(float) - (e0_h[:n] > H).astype(float))
            row["speed_diff"] = inference.two_sample_difference(reached_h, e0_h[e0_h <= H], statistic=np.median)
            e0_same = np.minimum(first(agents_at(group, 0.0, row["lr"]), 0.0), H + 1)
            row["failure_diff_same_lr"] = inference.mean_difference(
                (e_h > H).astype(float) - (e0_same[:len(e_h)] > H).astype(float))
            row["speed_diff_same_lr"] = inference.two_sample_difference(reached_h, e0_same[e0_same <= H],
                                                                       statistic=np.median)
            # the paper's reading of its training figure: whose seed-mean curve crosses the threshold first
            a = first_crossing(figure[beta]["curve"], spec.threshold, H)
            z = first_crossing(figure[0.0]["curve"], spec.threshold, H)
            row["authors"] = {"beta": a, "beta_lr": figure[beta]["lr"], "zero": z, "zero_lr": figure[0.0]["lr"],
                              "verdict": ("neither reaches it" if a is None and z is None else
                                          "sooner" if z is None or (a is not None and a < z) else
                                          "later" if a is None or a > z else "same episode")}
        rows.append(row)
    compared = [r for r in rows if "failure_diff" in r]
    adjusted = inference.holm([p for r in compared for p in (r["failure_diff"]["p"], r["speed_diff"]["p"])])
    for i, r in enumerate(compared):
        r["failure_p_holm"], r["speed_p_holm"] = float(adjusted[2 * i]), float(adjusted[2 * i + 1])
        # more failures / a later median are the claim's opposite: a positive difference contradicts it
        r["failure_verdict"] = inference.verdict_word(r["failure_diff"], r["failure_p_holm"], higher_is="contradicted")
        r["speed_verdict"] = inference.verdict_word(r["speed_diff"], r["speed_p_holm"], higher_is="contradicted")
        r["faster"], r["slower"] = r["speed_verdict"] == "supported", r["speed_verdict"] == "contradicted"
    return {"threshold": spec.threshold, "window": spec.moving_average, "train_episodes": spec.max_train_episodes,
            "budgets": budget_text(spec),
            "nominal_length": spec.nominal_length, "nominal_text": spec.value_text(spec.nominal_length),
            "rows": rows, "items": 2 * len(compared)}


def budget_text(spec) -> str:
    """'2000' or '2000 (beta 0: 5000)': the training episodes of the group's betas."""
    other = {b: spec.episodes_for(b) for b in spec.betas if spec.episodes_for(b) != spec.train_episodes}
    return f"{spec.train_episodes}" + (" (" + ", ".join(f"beta {b:g}: {n}" for b, n in sorted(other.items())) + ")"
                                       if other else "")


def verdict_convergence(c: Dict[str, Any]) -> str:
    compared = [r for r in c["rows"] if "failure_diff" in r]
    if not compared:
        return "not measured (needs beta = 0 and another beta)"
    at = c.get("nominal_text", f"l = {c['nominal_length']:g}")
    how = (f"training at {at}; Holm over {c['items']} items: per beta, the failure "
           "fraction (paired by seed) and the median episode among the seeds that reach it")
    parts = []
    for word, key, one, many in (("supported", "speed_verdict", "reaches it sooner", "reach it sooner"),
                                 ("contradicted", "speed_verdict", "reaches it later", "reach it later"),
                                 ("supported", "failure_verdict", "fails on fewer seeds", "fail on fewer seeds"),
                                 ("contradicted", "failure_verdict", "fails on more seeds", "fail on more seeds")):
        betas = [f"{r['beta']:g}" for r in compared if r[key] == word]
        if betas:
            parts.append(f"beta {', '.join(betas)} {one if len(betas) == 1 else many}")
    faster = [r for r in compared if r["speed_verdict"] == "supported" or r["failure_verdict"] == "supported"]
    slower = [r for r in compared if r["speed_verdict"] == "contradicted" or r["failure_verdict"] == "contradicted"]
    head = ("SUPPORTED" if faster and not slower and len(faster) == len(compared) else
            "PARTLY supported" if faster else "CONTRADICTED" if slower else "NOT SUPPORTED")
    return f"{head} ({how}): " + ("; ".join(parts) if parts else "no significant difference at any beta")


# ------------------------------------------------------------------ claim 2
def claim_acrobot_reinforce(groups: Sequence[Dict[str, Any]]) -> Dict[str, Any]:
    """Claim 2: REINFORCE without baseline fails on Acrobot (vs REINFORCE with baseline)."""
    by = {(g["spec"].env, g["spec"].algorithm): g for g in groups}
    plain, bl = by.get(("Acrobot", "r_reinforce")), by.get(("Acrobot", "reinforce_baseline"))
    if plain is None and bl is None:
        return {"measured": False, "why": "no Acrobot REINFORCE group in this run"}
    rows_out: List[Dict[str, Any]] = []
    out: Dict[str, Any] = {"measured": True, "rows": rows_out}
    for name, g in (("REINFORCE (beta=0)", plain), ("REINFORCE + baseline", bl)):
        if g is None:
            continue
        spec = g["spec"]
        li = spec.test_lengths.index(spec.nominal_length)
        ks = selected_agents(g, 0.0)
        means = seed_statistic(g, ks, li, "mean")
        failed = means <= -0.95 * spec.max_episode_steps      # the seed ends at the cap
        out["nominal_length"] = spec.nominal_length
        out["rows"].append({"method": name, "lr": select_lrs(g)[0.0], "test_mean": _ci(means),
                            "train_last": _ci(last_window_average(g["train_returns"][ks], spec.selection_window)),
                            "failed_seeds": int(failed.sum()), "seeds": len(ks), "failed": failed})
    if len(out["rows"]) == 2:
        out["difference"] = failure_difference(out["rows"][0]["failed"], out["rows"][1]["failed"])
        # the paper's reading of its training figure: the seed-mean curve without a baseline ends lower
        assert plain is not None and bl is not None   # two rows: both groups are here
        p, b = authors_training_curves(plain)[0.0], authors_training_curves(bl)[0.0]
        d = p["end"] - b["end"]
        out["authors"] = {"plain": p["end"], "plain_lr": p["lr"], "baseline": b["end"], "baseline_lr": b["lr"],
                          "verdict": "lower" if d < -1e-9 else "higher" if d > 1e-9 else "equal"}
    return out


def failure_difference(plain: np.ndarray, baseline: np.ndarray, n_boot: int = 4000, seed: int = 0) -> Dict[str, Any]:
    """Failed fraction without minus with a baseline, with a 95 % percentile bootstrap CI that
    resamples each method's seeds independently (the two groups share no initial weights).
    supported: the CI lies above 0 (REINFORCE without a baseline fails on more seeds)."""
    plain, baseline = np.asarray(plain, float), np.asarray(baseline, float)
    boot = percentile_bootstrap(lambda i, j: plain[i].mean(axis=1) - baseline[j].mean(axis=1),
                                (plain.size, baseline.size), n_boot=n_boot, seed=seed)
    boots, low, high = boot.distribution, boot.low, boot.high
    return {"estimate": float(plain.mean() - baseline.mean()), "low": float(low), "high": float(high),
            "supported": bool(low > 0), "contradicted": bool(high < 0), "p": inference.bootstrap_p_value(boots)}


def verdict_acrobot(c: Dict[str, Any]) -> str:
    d = c.get("difference")
    if d is None:
        return "not measured (needs both REINFORCE groups)"
    at = f" at l = {c['nominal_length']:g}" if "nominal_length" in c else ""
    ci = (f"{d['estimate']:+.2f} [{d['low']:+.2f}, {d['high']:+.2f}]; the fraction of seeds whose seed-mean "
          f"test return{at} is at the cap; one item, so no multiple-comparison correction")
    if d["supported"]:
        return f"SUPPORTED (failed fraction without minus with a baseline {ci})"
    if d["contradicted"]:
        return f"CONTRADICTED (the baseline fails on more seeds: {ci})"
    return f"NOT SUPPORTED (no significant difference in failed fraction: {ci})"


# ------------------------------------------------------------------ report
STATISTICS_NOTE = (
    "Statistics, named wherever they appear: **seed-mean** X = the mean over seeds of each seed's X "
    "over its own test episodes, with a 95 % percentile bootstrap CI across seeds; **pooled** CVaR = "
    "the Acerbi-Tasche CVaR of all seeds' test episodes together (the atom at VaR gets its fractional "
    "weight), CI resampling seeds; **" + AUTHORS_PLOT + "** = the authors' plot script's numbers: "
    "'CVaR_a' = x[x <= np.quantile(x, a)].mean() of the pooled returns (the plain mean whenever fewer "
    "than a of the episodes lie below the cap), and the maximum over learning rates taken separately "
    "for each length and each metric. Verdicts use the seed-mean statistics, each item's p-value "
    "(bootstrap) Holm-corrected across the items of its claim.")


def _authors_section(groups: Sequence[Dict[str, Any]]) -> List[str]:
    lines = [f"## The authors' plot, {AUTHORS_PLOT}", "",
             "Per beta and pole length: mean / CVaR_0.1 / CVaR_0.9 of the pooled test returns, each with the "
             "learning rate at which it is highest (each metric and each length picks its own lr, as their "
             "script does). Not the project's statistics: see the claims below for those.", ""]
    for g in groups:
        table = authors_plot_table(g)
        spec = g["spec"]
        if table is None:
            lines += [f"**{spec.name}**: not computable from this folder's data (it keeps per-seed summaries, "
                      "not the raw test returns that these pooled numbers need).", ""]
            continue
        lines += [f"**{spec.name}** ({len(spec.lrs)} lr{'s' if len(spec.lrs) != 1 else ''}: {_lengths(spec.lrs)})", ""]
        rows = []
        for beta, d in table.items():
            cells = []
            for li in range(len(spec.test_lengths)):
                metrics = ("mean", "cvar_0.1", "cvar_0.9")
                lrs = [float(d[m + "_lr"][li]) for m in metrics]
                if len(spec.lrs) > 1 and len(set(lrs)) > 1:      # one point, several lrs: name each
                    cells.append(" / ".join(f"{d[m][li]:.1f} (lr {lr:g})" for m, lr in zip(metrics, lrs)))
                else:
                    cells.append(" / ".join(f"{d[m][li]:.1f}" for m in metrics)
                                 + (f" (lr {lrs[0]:g})" if len(spec.lrs) > 1 else ""))
            rows.append([f"{beta:g}"] + cells)
        lines += markdown.table(["beta"] + [spec.value_text(x) for x in spec.test_lengths], rows)
        lines.append("")
    return lines


def _side_by_side(groups: Sequence[Dict[str, Any]]) -> List[str]:
    lines = ["## The claims' verdicts side by side", "",
             "Each item under the project's statistics (seed-mean, Holm; claims 1 and 4 also pooled) and as the "
             f"paper's own figures show it: claims 1 and 4 {AUTHORS_PLOT}, claims 2 and 3 {AUTHORS_FIGURE} (the seed-mean "
             "moving-average training return at the lr whose curve ends highest). The authors' numbers have "
             "no test: their column gives the direction only.", "",
             "**Claim 1** (risk aversion keeps CVaR_0.1 up at the extreme lengths)", ""]
    lengths_only = all(g["spec"].sweep_parameter == "pole_length" for g in groups)
    header = ["group", "length" if lengths_only else "test value", "beta", "seed-mean CVaR_0.1 difference", "verdict", "pooled CVaR_0.1 difference",
              "verdict", f"CVaR_0.1 {AUTHORS_PLOT}: beta / beta=0", "direction"]
    rows = []
    for g in groups:
        c = claim_robustness(g)
        for r in c.get("rows", []) if c["measured"] else []:
            a = r["authors"]
            auth = (f"{a['beta']:.1f} / {a['zero']:.1f}", a["verdict"]) if a else ("n/a", "n/a")
            at = f"{r['pole_length']:g}" if lengths_only else g["spec"].value_text(r["pole_length"])
            rows.append([g['spec'].name, at, f"{r['beta']:g}", _fmt_ci(r['diff']),
                         r['verdict'], _fmt_ci(r['pooled_diff']), r['pooled_verdict'], auth[0], auth[1]])
    lines += markdown.table(header, rows) if rows else ["Not measured in this run (needs beta = 0 and a beta < 0)."]
    c2 = claim_acrobot_reinforce(groups)
    if c2.get("authors"):
        d, a = c2["difference"], c2["authors"]
        word = "supported" if d["supported"] else "contradicted" if d["contradicted"] else "n.s."
        lines += ["", "**Claim 2** (REINFORCE without a baseline fails on Acrobot)", ""]
        lines += markdown.table(
            ["seeds at the cap, without / with a baseline", "difference", "verdict",
             f"training curve's end {AUTHORS_FIGURE}: without (lr) / with (lr)", "direction"],
            [[f"{c2['rows'][0]['failed_seeds']}/{c2['rows'][0]['seeds']} / "
              f"{c2['rows'][1]['failed_seeds']}/{c2['rows'][1]['seeds']}",
              f"{d['estimate']:+.2f} [{d['low']:+.2f}, {d['high']:+.2f}]", word,
              f"{a['plain']:.1f} ({a['plain_lr']:g}) / {a['baseline']:.1f} ({a['baseline_lr']:g})", a["verdict"]]])
    rows = []
    for g in groups:
        c = claim_convergence(g)
        for r in (r for r in c["rows"] if "authors" in r):
            a = r["authors"]
            rows.append([g["spec"].name, f"{r['beta']:g}", f"{c['threshold']:g}", str(r["horizon"]),
                         _fmt_ci(r["failure_diff"], 2), r["failure_verdict"], _fmt_ci(r["speed_diff"], 0),
                         r["speed_verdict"],
                         f"{a['beta'] or 'never'} ({a['beta_lr']:g}) / {a['zero'] or 'never'} ({a['zero_lr']:g})",
                         a["verdict"]])
    if rows:
        lines += ["", "**Claim 3** (risk-sensitive variants converge in fewer episodes; over the shorter budget "
                  "of the two betas)", ""]
        lines += markdown.table(["group", "beta", "threshold", "episodes compared", "failure fraction difference",
                                 "verdict", "median episode difference (seeds that reach it)", "verdict",
                                 f"episode the curve reaches it {AUTHORS_FIGURE}: beta (lr) / beta=0 (lr)",
                                 "direction"], rows)
    rows = []
    for g in groups:
        c = claim_nominal(g)
        for r in c.get("rows", []) if c["measured"] else []:
            a = r["authors"]
            auth = (f"{a['beta']:.1f} / {a['zero']:.1f}", a["verdict"]) if a else ("n/a", "n/a")
            rows.append([g["spec"].name, f"{r['beta']:g}", _fmt_ci(r["diff"]), r["verdict"], _fmt_ci(r["mean_diff"]),
                         _fmt_ci(r["pooled_diff"]), r["pooled_verdict"], auth[0], auth[1]])
    if rows:
        lines += ["", "**Claim 4** (at the nominal length, risk-sensitive betas vary less, at the same mean)", ""]
        lines += markdown.table(["group", "beta", "seed-mean CVaR_0.1 difference", "verdict", "seed-mean mean difference",
                                 "pooled CVaR_0.1 difference", "verdict", f"CVaR_0.1 {AUTHORS_PLOT}: beta / beta=0",
                                 "direction"], rows)
    lines.append("")
    return lines


def report_markdown(groups: Sequence[Dict[str, Any]], command: str, wall_seconds: Optional[float],
                    figures: Dict[str, List[str]], preset_name: str) -> str:
    from .presets import SELECTION

    lines = ["# rsrl sweep: reproduction of *Risk-Sensitive RL with Exponential Criteria*", ""]
    lines += [f"Command: `{command}`", ""]
    notes = sorted({g["provenance"] for g in groups if g.get("provenance")})
    lines += [f"> {n}" for n in notes] + ([""] if notes else [])
    if wall_seconds is not None:
        lines += [f"Wall time of the whole sweep (this process, incl. resumed parts): {wall_seconds / 60:.1f} min", ""]
    rows = []
    for g in groups:
        s = g["spec"]
        rate = g["train_agent_steps"] / g["train_seconds"] if g["train_seconds"] else float("nan")
        selection = (f" + {s.K_train - s.K} selection agents ({len(s.lrs)} x {len(s.betas)} x {s.selection_seeds}, "
                     "trained only)" if g.get("selection_agents") else "")
        rows.append([s.name, f"{s.K} ({len(s.lrs)} x {len(s.betas)} x {s.seeds}){selection}", budget_text(s),
                     f"{s.test_episodes} x {len(s.test_lengths)}", s.max_episode_steps,
                     s.length_convention if s.sweep_parameter == "pole_length" else
                     f"swept: {s.parameter_label()} = {_lengths(s.test_lengths)}",
                     f"{g['train_seconds']:.0f}", f"{rate:,.0f}", f"{g['test_seconds']:.0f}"])
    lines += markdown.table(["group", "agents (lrs x betas x seeds)", "train episodes", "test episodes x lengths",
                             "cap", "convention", "train s", "agent-steps/s", "test s"], rows)
    # the weight form is Alg. 1's (variant paper); the authors' update has its own weight
    forms = sorted({g["spec"].weight_form for g in groups
                    if g["spec"].algorithm == "r_reinforce" and g["spec"].variant == "paper"})
    form_note = (f" R-REINFORCE weight form: {', '.join(forms)} (alg1 = (1/beta) e^{{beta R}} as in Alg. 1; "
                 "centred = (e^{beta R} - 1)/beta; the others: weights.py).") if forms else ""
    critics = sorted({(g["spec"].name, g["spec"].variant, g["spec"].critic_lr_ratio,
                       g["spec"].critic_hidden or g["spec"].hidden, g["spec"].hidden)
                      for g in groups if g["spec"].algorithm == "r_ac"})
    critic_note = "".join(f" {name}: variant {variant}, critic lr {ratio:g} x actor lr, critic {width} hidden "
                          f"units (actor {hidden})." for name, variant, ratio, width, hidden in critics)
    critic_note += "".join(f" {g['spec'].name}: variant {g['spec'].variant}." for g in groups
                           if g["spec"].algorithm != "r_ac" and g["spec"].variant != "paper")
    critic_note += "".join(
        f" {g['spec'].name}: its agents were trained for another sweep (`--agents-from`), held here at their "
        "training " + ", ".join(f"{k} = {v:g}" for k, v in g["spec"].held_parameters.items()) + "."
        for g in groups if g["spec"].held_parameters)
    ruled = [g["spec"].name for g in groups if g["spec"].cut_lr >= 0]
    rule_note = (f" The authors' stop-learning rule is on for {', '.join(ruled)}"
                 + (f" (off for {', '.join(g['spec'].name for g in groups if g['spec'].cut_lr < 0)})"
                    if len(ruled) < len(groups) else "") + "." if ruled else "")
    budgets = [f"{g['spec'].name} {budget_text(g['spec'])}" for g in groups]
    lines += ["", f"Preset `{preset_name}`. gamma {groups[0]['spec'].gamma}, Adam, test policy: "
              f"{groups[0]['spec'].test_policy} (frozen).{form_note}{critic_note}{rule_note} Training episodes "
              f"per beta: {'; '.join(budgets)}.", ""]
    lines += [STATISTICS_NOTE, ""]
    lines += ["## Learning-rate selection", "",
              "Rule: " + SELECTION.format(window=groups[0]["spec"].selection_window) + ". "
              "(The paper chose by visual inspection; its plot scripts take the maximum over lrs per length "
              "and metric, shown in its own section below.)", ""]
    rows = []
    for g in groups:
        s = g["spec"]
        for beta, d in selection_summary(g).items():
            def per(scores):
                return ", ".join(f"{lr:g}: {v:.1f}" for lr, v in scores.items())
            if d["disjoint"]:
                rows.append([s.name, f"{beta:g}", f"{d['lr']:g}", f"selection seeds ({s.selection_seeds}): " + per(d["scores"]),
                             f"{d['measuring_lr']:g}" + (" (same)" if d["measuring_lr"] == d["lr"] else ""),
                             per(d["measuring_scores"])])
            else:
                rows.append([s.name, f"{beta:g}", f"{d['lr']:g}", "the measuring seeds themselves (selection_seeds 0)",
                             f"{d['measuring_lr']:g} (same)", per(d["measuring_scores"])])
    lines += markdown.table(["group", "beta", "selected lr (used)", "chosen on: mean last-window train return per lr",
                             "lr the measuring seeds would choose", "measuring seeds: mean last-window train return per lr"],
                            rows)
    lines += ["", "The claims below use the selected lr of each beta, chosen on selection agents whose seeds "
              "(base seed + 10000 + j) none of the measuring agents has, so the seeds that measure a claim did not "
              "also pick its lr; the measuring seeds' own choice is shown for comparison only. Selection agents "
              "are trained in the same batch, never tested. A group with selection_seeds 0 (or a folder from "
              "before selection agents existed) chose on its measuring seeds.", ""]

    # claim 1
    lengths_only = all(g["spec"].sweep_parameter == "pole_length" for g in groups)
    extremes = "the extreme pole lengths" if lengths_only else "the extreme test values of the swept parameter"
    lines += ["## Claim 1: risk aversion keeps CVaR_0.1 up under perturbation", "",
              f"Measured: per seed, CVaR_0.1 of its test returns at {extremes}; the difference "
              "beta<0 minus beta=0 is paired by seed index (same initial weights, same test episodes). "
              "p: bootstrap, Holm-corrected across the group's (length, beta) items.", ""]
    for g in groups:
        c = claim_robustness(g)
        lines += [f"**{g['spec'].name}: {verdict_robustness(c)}**", ""]
        if not c["measured"]:
            lines += [c["why"], ""]
            continue
        lines += [f"Beside it: {verdict_robustness_pooled(c)}. {verdict_robustness_authors(c)}.", ""]
        header = ["length" if g["spec"].sweep_parameter == "pole_length" else g["spec"].parameter_label(),
                  "beta (lr)", "seed-mean CVaR_0.1, beta", "seed-mean CVaR_0.1, beta=0",
                  "difference (seed-mean, paired)", "p (Holm)", "verdict",
                  "difference vs beta=0 at the same lr (seed-mean)", "pooled CVaR_0.1 beta / beta=0",
                  "pooled difference", f"CVaR_0.1 {AUTHORS_PLOT}: beta (lr) / beta=0 (lr)"]
        rows = []
        for r in c["rows"]:
            pooled = (f"{r['pooled_beta']['estimate']:.1f} / {r['pooled_zero']['estimate']:.1f}"
                      if r["pooled_beta"] is not None else "n/a")
            a = r["authors"]
            auth = f"{a['beta']:.1f} ({a['beta_lr']:g}) / {a['zero']:.1f} ({a['zero_lr']:g})" if a else "n/a"
            rows.append([f"{r['pole_length']:g}", f"{r['beta']:g} ({r['lr']:g})", _fmt_ci(r['cvar_beta']),
                         _fmt_ci(r['cvar_zero']), _fmt_ci(r['diff']), f"{_fmt_p(r['diff']['p'])} ({_fmt_p(r['p_holm'])})",
                         r['verdict'], _fmt_ci(r['diff_same_lr']), pooled, _fmt_ci(r['pooled_diff']), auth])
        lines += markdown.table(header, rows)
        lines.append("")

    # claim 2
    c2 = claim_acrobot_reinforce(groups)
    lines += ["## Claim 2: REINFORCE without a baseline fails on Acrobot", ""]
    if not c2["measured"] and all(g["spec"].continuous for g in groups):
        lines += ["Does not apply: the claim is about Acrobot, and this run has only continuous-control groups.", ""]
    elif not c2["measured"]:
        lines += [f"Not measured: {c2['why']} (run `rsrl sweep --preset paper --env Acrobot "
                  "--algorithm r_reinforce reinforce_baseline`).", ""]
    else:
        lines += markdown.table(
            ["method", "lr", "seed-mean test return at nominal", "seed-mean last-window train return",
             "seeds at the cap (seed's mean test return <= -0.95 cap)"],
            [[r['method'], f"{r['lr']:g}", _fmt_ci(r['test_mean']), _fmt_ci(r['train_last']),
              f"{r['failed_seeds']}/{r['seeds']}"] for r in c2["rows"]])
        lines += ["", f"**{verdict_acrobot(c2)}**; CI: 95% bootstrap over each method's seeds.", ""]

    # claim 3
    lines += ["## Claim 3: risk-sensitive variants converge in fewer episodes", "",
              "A seed reaches the threshold at the first training episode whose moving average is at or above "
              "it. Two items per beta, each against beta = 0 and never mixed: the failure fraction (seeds that "
              "never reach it; Wilson 95 % interval; the difference paired by seed) and the median episode among "
              "the seeds that reach it (seeds resampled per beta). Holm across the group's items. The `cc` "
              "figure draws the fraction of seeds that have reached it by each episode.", ""]
    for g in groups:
        c = claim_convergence(g)
        lines += [f"**{g['spec'].name}: {verdict_convergence(c)}**", "",
                  f"Threshold {c['threshold']:g} on the {c['window']}-episode moving average, "
                  f"{c['budgets']} training episodes (each beta's row over its own budget; its comparison "
                  "with beta = 0 over the shorter of the two budgets).", ""]
        header = ["beta", "lr", "training episodes", "failure fraction (never reach)", "minus beta=0 (paired)", "p (Holm)", "verdict",
                  "median episode, seeds that reach", "minus beta=0", "p (Holm)", "verdict",
                  "at the same lr: failure diff / median diff"]
        rows = []
        for r in c["rows"]:
            f = r["failure"]
            fail = f"{f['never']}/{f['seeds']} = {f['estimate']:.2f} [{f['low']:.2f}, {f['high']:.2f}]"
            med = f"{r['median_reached']:.0f} (of {r['reached']})" if r["reached"] else "- (none reach it)"
            if "failure_diff" in r:
                cells = [_fmt_ci(r["failure_diff"], 2), f"{_fmt_p(r['failure_diff']['p'])} ({_fmt_p(r['failure_p_holm'])})",
                         r["failure_verdict"], med, _fmt_ci(r["speed_diff"], 0),
                         f"{_fmt_p(r['speed_diff']['p'])} ({_fmt_p(r['speed_p_holm'])})", r["speed_verdict"],
                         f"{_fmt_ci(r['failure_diff_same_lr'], 2)} / {_fmt_ci(r['speed_diff_same_lr'], 0)}"]
            else:
                cells = ["reference", "-", "-", med, "reference", "-", "-", "-"]
            rows.append([f"{r['beta']:g}", f"{r['lr']:g}", str(r["budget"]), fail] + cells)
        lines += markdown.table(header, rows)
        lines.append("")

    # claim 4
    lines += ["## Claim 4: at the nominal length, risk-sensitive betas vary less, at the same mean", "",
              "The paper's training-and-testing figures: the risk-sensitive betas (either sign) \"converge to a "
              "near-optimal policy that shows reduced variation across different runs, as indicated by the "
              "CVaR_0.1 and CVaR_0.9 values\" at the nominal length, while \"the mean value performance is not "
              "significantly different\". Measured as claim 1 at the nominal length, for every beta != 0: the "
              "seed-mean CVaR_0.1 difference, paired by seed, Holm across the group's betas; beside it the "
              "seed-mean mean difference (the paper expects none).", ""]
    for g in groups:
        c = claim_nominal(g)
        lines += [f"**{g['spec'].name}: {verdict_nominal(c)}**", ""]
        if not c["measured"]:
            lines += [c["why"], ""]
            continue
        rows = []
        for r in c["rows"]:
            a = r["authors"]
            auth = f"{a['beta']:.1f} ({a['beta_lr']:g}) / {a['zero']:.1f} ({a['zero_lr']:g})" if a else "n/a"
            rows.append([f"{r['beta']:g} ({r['lr']:g})", _fmt_ci(r["cvar_beta"]), _fmt_ci(r["cvar_zero"]),
                         _fmt_ci(r["diff"]), f"{_fmt_p(r['diff']['p'])} ({_fmt_p(r['p_holm'])})", r["verdict"],
                         _fmt_ci(r["mean_diff"]), _fmt_ci(r["pooled_diff"]), auth])
        lines += markdown.table(["beta (lr)", "seed-mean CVaR_0.1, beta", "seed-mean CVaR_0.1, beta=0",
                                 "difference (seed-mean, paired)", "p (Holm)", "verdict",
                                 "seed-mean mean difference", "pooled CVaR_0.1 difference",
                                 f"CVaR_0.1 {AUTHORS_PLOT}: beta (lr) / beta=0 (lr)"], rows)
        lines.append("")

    lines += _authors_section(groups)
    lines += _side_by_side(groups)

    lines += ["## Figures", ""]
    for name, files in figures.items():
        for f in files:
            lines.append(f"![{name}]({f})")
        lines.append("")
    lines += ["Figure types: `tt` = per beta, mean and CVaR_0.1 / CVaR_0.9 across seeds of the "
              "moving-average training return, then the test episodes at the nominal length; `ll` = "
              "seed-mean mean and CVaR_0.1 with seed-bootstrap bands, and the pooled (Acerbi-Tasche) CVaR_0.1 / "
              f"CVaR_0.9, vs pole length; `ll_authors` = mean, CVaR_0.1, CVaR_0.9 vs pole length {AUTHORS_PLOT}; "
              "`bb` = the project's statistics vs beta at three lengths; `cc` = fraction of seeds that have "
              "reached the claim-3 threshold by each training episode (Wilson bands), and the failure fraction.", ""]
    return "\n".join(lines)
