"""Results of a sweep: learning-rate selection, the tidy table, the per-claim Markdown report.

Input is what engine.run_group returns (or load_group reads back from a run directory):
the group's spec, agent rows, train returns [K, N] and test returns [K, L, E].
Confidence intervals are percentile bootstraps across SEEDS (rsrl_eval_node.risk_metrics.
bootstrap_ci): each seed contributes one number (its statistic over its own test episodes), so
the interval says how much the result moves with the training seed.
"""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence

import numpy as np

ALPHAS = (0.1, 0.9)
TABLE_COLUMNS = ["env", "algorithm", "beta", "lr", "seed_index", "seed", "agent", "selected",
                 "pole_length", "n", "mean", "std", "var_0.1", "var_0.9", "cvar_0.1", "cvar_0.9",
                 "cvar_cond_mean_0.1", "cvar_cond_mean_0.9", "entropic_risk_beta", "train_last_avg"]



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
    return {"spec": spec, "agents": spec.agents(), "train_returns": train, "train_lengths": lengths,
            "test_returns": test, "train_seconds": tt["train_seconds"],
            "train_agent_steps": tt["train_agent_steps"], "test_seconds": te["test_seconds"]}


# ------------------------------------------------------------------ selection
def last_window_average(train: np.ndarray, window: int) -> np.ndarray:
    """[K] average training return over each agent's last `window` episodes."""
    return train[:, -min(window, train.shape[1]):].mean(axis=1)


def select_lrs(group: Dict[str, Any]) -> Dict[float, float]:
    """beta -> selected lr: highest mean over seeds of the last-window training average; ties -> smaller lr."""
    spec, rows = group["spec"], group["agents"]
    score = last_window_average(group["train_returns"], spec.selection_window)
    chosen: Dict[float, float] = {}
    for beta in spec.betas:
        best_lr: Optional[float] = None
        best_score = -math.inf
        for lr in sorted(spec.lrs):
            ks = [r["agent"] for r in rows if r["beta"] == beta and r["lr"] == lr]
            s = float(np.mean(score[ks]))
            if best_lr is None or s > best_score + 1e-12:
                best_lr, best_score = lr, s
        assert best_lr is not None, "a group with no lr"
        chosen[beta] = best_lr
    return chosen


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
    last = last_window_average(group["train_returns"], spec.selection_window)
    out = []
    for li, length in enumerate(spec.test_lengths):
        summ = risk_summary(test[:, li], ALPHAS)  # vectorised over agents
        for r in rows:
            k = r["agent"]
            out.append({
                "env": spec.env, "algorithm": spec.algorithm, "beta": r["beta"], "lr": r["lr"],
                "seed_index": r["seed_index"], "seed": r["seed"], "agent": k,
                "selected": int(chosen[r["beta"]] == r["lr"]), "pole_length": length,
                "n": summ.n, "mean": float(summ.mean[k]), "std": float(summ.std[k]),
                "var_0.1": float(summ.value_at_risk[k, 0]), "var_0.9": float(summ.value_at_risk[k, 1]),
                "cvar_0.1": float(summ.cvar[k, 0]), "cvar_0.9": float(summ.cvar[k, 1]),
                "cvar_cond_mean_0.1": float(summ.cvar_conditional_mean[k, 0]),
                "cvar_cond_mean_0.9": float(summ.cvar_conditional_mean[k, 1]),
                "entropic_risk_beta": float(entropic_risk(test[k, li], r["beta"])),
                "train_last_avg": float(last[k]),
            })
    return out


def write_table(rows: Sequence[Dict[str, Any]], path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=TABLE_COLUMNS)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})


def write_curves(groups: Sequence[Dict[str, Any]], path: Path) -> None:
    """Per agent per episode training returns (+ agent metadata), compactly (int16 if integral)."""
    arrays = {}
    for g in groups:
        name = g["spec"].name
        tr = g["train_returns"]
        integral = np.all(np.isfinite(tr)) and np.all(tr == np.round(tr)) and np.abs(tr).max() < 32767
        arrays[f"{name}/train_returns"] = tr.astype(np.int16) if integral else tr.astype(np.float32)
        arrays[f"{name}/beta"] = np.array([r["beta"] for r in g["agents"]])
        arrays[f"{name}/lr"] = np.array([r["lr"] for r in g["agents"]])
        arrays[f"{name}/seed"] = np.array([r["seed"] for r in g["agents"]])
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **arrays)


# ------------------------------------------------------------------ claims
def _ci(values: np.ndarray, seed: int = 0) -> Dict[str, float]:
    from rsrl_eval_node.risk_metrics import bootstrap_ci

    values = np.asarray(values, dtype=float)
    if values.size < 2:
        v = float(values.mean()) if values.size else float("nan")
        return {"estimate": v, "low": float("nan"), "high": float("nan"), "n": int(values.size)}
    ci = bootstrap_ci(values, "mean", n_boot=4000, seed=seed)
    return {"estimate": float(ci.estimate), "low": float(ci.low), "high": float(ci.high), "n": int(values.size)}


def _fmt_ci(c: Dict[str, float], digits: int = 1) -> str:
    if math.isnan(c["low"]):
        return f"{c['estimate']:.{digits}f} (n={c['n']}, no CI)"
    return f"{c['estimate']:.{digits}f} [{c['low']:.{digits}f}, {c['high']:.{digits}f}]"


def per_seed_cvar(test: np.ndarray, alpha: float) -> np.ndarray:
    from rsrl_eval_node.risk_metrics import cvar

    return np.asarray(cvar(test, alpha))


def claim_robustness(group: Dict[str, Any]) -> Dict[str, Any]:
    """Claim 1: risk aversion (beta < 0) keeps CVaR_0.1 up at the extreme test lengths vs beta = 0."""
    from rsrl_eval_node.risk_metrics import cvar

    spec, test = group["spec"], group["test_returns"]
    if 0.0 not in spec.betas or not any(b < 0 for b in spec.betas):
        return {"measured": False, "why": f"{spec.name} has no beta = 0 and beta < 0 pair"}
    base = selected_agents(group, 0.0)
    rows_out: List[Dict[str, Any]] = []
    out: Dict[str, Any] = {"measured": True, "rows": rows_out}
    for length in spec.extreme_lengths or [spec.test_lengths[0], spec.test_lengths[-1]]:
        li = spec.test_lengths.index(length)
        c0 = per_seed_cvar(test[base, li], 0.1)
        for beta in sorted(b for b in spec.betas if b < 0):
            ks = selected_agents(group, beta)
            n = min(len(ks), len(base))
            cb = per_seed_cvar(test[ks, li], 0.1)
            diff = _ci(cb[:n] - c0[:n])
            lr = select_lrs(group)[beta]
            c0_same = per_seed_cvar(test[agents_at(group, 0.0, lr), li], 0.1)
            out["rows"].append({"lr": lr, "diff_same_lr": _ci(cb - c0_same),
                "pole_length": length, "beta": beta,
                "cvar_beta": _ci(cb), "cvar_zero": _ci(c0), "diff": diff,
                "pooled_beta": float(cvar(test[ks, li].ravel(), 0.1)),
                "pooled_zero": float(cvar(test[base, li].ravel(), 0.1)),
                "supported": bool(diff["low"] > 0), "contradicted": bool(diff["high"] < 0)})
    return out


def episodes_to_threshold(train: np.ndarray, threshold: float, window: int) -> np.ndarray:
    """[K] first episode (1-based) whose trailing moving average reaches threshold; N+1 if never."""

    ma = moving_average(train, window)
    hit = ma >= threshold
    first = np.where(hit.any(axis=1), hit.argmax(axis=1) + 1, train.shape[1] + 1)
    return first


def claim_convergence(group: Dict[str, Any]) -> Dict[str, Any]:
    """Claim 3: episodes until the moving-average training return reaches spec.threshold, per beta."""
    spec, train = group["spec"], group["train_returns"]
    rows = []
    base = selected_agents(group, 0.0) if 0.0 in spec.betas else None
    e0 = episodes_to_threshold(train[base], spec.threshold, spec.moving_average) if base else None
    for beta in spec.betas:
        ks = selected_agents(group, beta)
        e = episodes_to_threshold(train[ks], spec.threshold, spec.moving_average)
        row = {"beta": beta, "lr": select_lrs(group)[beta], "episodes": _ci(e),
               "median": float(np.median(e)), "never": int((e > train.shape[1]).sum()), "seeds": len(ks)}
        if e0 is not None and beta != 0.0:
            n = min(len(e), len(e0))
            row["diff"] = _ci(e[:n] - e0[:n])
            row["faster"] = bool(row["diff"]["high"] < 0)
            row["slower"] = bool(row["diff"]["low"] > 0)
            e0_same = episodes_to_threshold(train[agents_at(group, 0.0, row["lr"])], spec.threshold,
                                            spec.moving_average)
            row["diff_same_lr"] = _ci(e - e0_same)
        rows.append(row)
    return {"threshold": spec.threshold, "window": spec.moving_average, "rows": rows}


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
        means = g["test_returns"][ks, li].mean(axis=1)
        failed = means <= -0.95 * spec.max_episode_steps      # the seed ends at the cap
        out["rows"].append({"method": name, "lr": select_lrs(g)[0.0], "test_mean": _ci(means),
                            "train_last": _ci(last_window_average(g["train_returns"][ks], spec.selection_window)),
                            "failed_seeds": int(failed.sum()), "seeds": len(ks), "failed": failed})
    if len(out["rows"]) == 2:
        out["difference"] = failure_difference(out["rows"][0]["failed"], out["rows"][1]["failed"])
    return out


def failure_difference(plain: np.ndarray, baseline: np.ndarray, n_boot: int = 4000, seed: int = 0) -> Dict[str, Any]:
    """Failed fraction without minus with a baseline, with a 95 % percentile bootstrap CI that
    resamples each method's seeds independently (the two groups share no initial weights).
    supported: the CI lies above 0 (REINFORCE without a baseline fails on more seeds)."""
    rng = np.random.default_rng(seed)
    plain, baseline = np.asarray(plain, float), np.asarray(baseline, float)
    boots = (rng.choice(plain, (n_boot, plain.size)).mean(axis=1)
             - rng.choice(baseline, (n_boot, baseline.size)).mean(axis=1))
    low, high = np.percentile(boots, [2.5, 97.5])
    return {"estimate": float(plain.mean() - baseline.mean()), "low": float(low), "high": float(high),
            "supported": bool(low > 0), "contradicted": bool(high < 0)}


def verdict_acrobot(c: Dict[str, Any]) -> str:
    d = c.get("difference")
    if d is None:
        return "not measured (needs both REINFORCE groups)"
    ci = f"{d['estimate']:+.2f} [{d['low']:+.2f}, {d['high']:+.2f}]"
    if d["supported"]:
        return f"SUPPORTED (failed fraction without minus with a baseline {ci})"
    if d["contradicted"]:
        return f"CONTRADICTED (the baseline fails on more seeds: {ci})"
    return f"NOT SUPPORTED (no significant difference in failed fraction: {ci})"


def verdict_robustness(c: Dict[str, Any]) -> str:
    if not c["measured"]:
        return "not measured"
    sup = sum(r["supported"] for r in c["rows"])
    con = sum(r["contradicted"] for r in c["rows"])
    n = len(c["rows"])
    if sup == n:
        return "SUPPORTED at every extreme length and beta < 0 tested"
    if sup:
        return f"PARTLY supported ({sup}/{n} (length, beta) pairs with the CI above 0; {con} below 0)"
    if con:
        return f"CONTRADICTED ({con}/{n} pairs with beta < 0 significantly WORSE; none better)"
    return "NOT SUPPORTED (no (length, beta) pair with a CI of the difference above 0)"


# ------------------------------------------------------------------ report
def report_markdown(groups: Sequence[Dict[str, Any]], command: str, wall_seconds: Optional[float],
                    figures: Dict[str, List[str]], preset_name: str) -> str:
    from .presets import SELECTION

    lines = ["# rsrl sweep: reproduction of *Risk-Sensitive RL with Exponential Criteria*", ""]
    lines += [f"Command: `{command}`", ""]
    if wall_seconds is not None:
        lines += [f"Wall time of the whole sweep (this process, incl. resumed parts): {wall_seconds / 60:.1f} min", ""]
    lines += ["| group | agents (lrs x betas x seeds) | train episodes | test episodes x lengths | "
              "cap | convention | train s | agent-steps/s | test s |", "|---|---|---|---|---|---|---|---|---|"]
    for g in groups:
        s = g["spec"]
        rate = g["train_agent_steps"] / g["train_seconds"] if g["train_seconds"] else float("nan")
        lines.append(f"| {s.name} | {s.K} ({len(s.lrs)} x {len(s.betas)} x {s.seeds}) | {s.train_episodes} | "
                     f"{s.test_episodes} x {len(s.test_lengths)} | {s.max_episode_steps} | {s.length_convention} | "
                     f"{g['train_seconds']:.0f} | {rate:,.0f} | {g['test_seconds']:.0f} |")
    forms = sorted({g["spec"].weight_form for g in groups if g["spec"].algorithm == "r_reinforce"})
    form_note = (f" R-REINFORCE weight form: {', '.join(forms)} (alg1 = (1/beta) e^{{beta R}} as in Alg. 1; "
                 "centred = (e^{beta R} - 1)/beta).") if forms else ""
    critics = sorted({(g["spec"].name, g["spec"].variant, g["spec"].critic_lr_ratio,
                       g["spec"].critic_hidden or g["spec"].hidden, g["spec"].hidden)
                      for g in groups if g["spec"].algorithm == "r_ac"})
    critic_note = "".join(f" {name}: variant {variant}, critic lr {ratio:g} x actor lr, critic {width} hidden "
                          f"units (actor {hidden})." for name, variant, ratio, width, hidden in critics)
    lines += ["", f"Preset `{preset_name}`. gamma {groups[0]['spec'].gamma}, Adam, test policy: "
              f"{groups[0]['spec'].test_policy} (frozen).{form_note}{critic_note}", ""]
    lines += ["## Learning-rate selection", "",
              "Rule: " + SELECTION.format(window=groups[0]["spec"].selection_window) + ". "
              "(The paper chose by visual inspection.)", "",
              "| group | beta | selected lr | mean last-window train return per lr |", "|---|---|---|---|"]
    for g in groups:
        s = g["spec"]
        last = last_window_average(g["train_returns"], s.selection_window)
        chosen = select_lrs(g)
        for beta in s.betas:
            per = ", ".join(f"{lr:g}: {np.mean(last[[r['agent'] for r in g['agents'] if r['beta'] == beta and r['lr'] == lr]]):.1f}"
                            for lr in s.lrs)
            lines.append(f"| {s.name} | {beta:g} | {chosen[beta]:g} | {per} |")
    lines += ["", "All numbers below use the selected lr of each beta. CIs: 95% percentile bootstrap "
              "across seeds (each seed = its own statistic over its test episodes).", ""]

    # claim 1
    lines += ["## Claim 1: risk aversion keeps CVaR_0.1 up under perturbation", "",
              "Measured: per seed, CVaR_0.1 of its test returns at the extreme pole lengths; the "
              "difference beta<0 minus beta=0 is paired by seed index (same initial weights, same test "
              "episodes). 'Pooled' = CVaR_0.1 of all seeds' test returns together, as the authors plot.", ""]
    for g in groups:
        c = claim_robustness(g)
        lines += [f"**{g['spec'].name}: {verdict_robustness(c)}** (verdict on the selected-lr comparison)", ""]
        if not c["measured"]:
            lines += [c["why"], ""]
            continue
        lines += ["| length | beta (lr) | CVaR_0.1 beta (seed mean) | CVaR_0.1 beta=0 | difference | "
                  "difference vs beta=0 at the same lr | pooled beta / beta=0 |",
                  "|---|---|---|---|---|---|---|"]
        for r in c["rows"]:
            lines.append(f"| {r['pole_length']:g} | {r['beta']:g} ({r['lr']:g}) | {_fmt_ci(r['cvar_beta'])} | "
                         f"{_fmt_ci(r['cvar_zero'])} | {_fmt_ci(r['diff'])} | {_fmt_ci(r['diff_same_lr'])} | "
                         f"{r['pooled_beta']:.1f} / {r['pooled_zero']:.1f} |")
        lines.append("")

    # claim 2
    c2 = claim_acrobot_reinforce(groups)
    lines += ["## Claim 2: REINFORCE without a baseline fails on Acrobot", ""]
    if not c2["measured"]:
        lines += [f"Not measured: {c2['why']} (run `rsrl sweep --preset paper --env Acrobot "
                  "--algorithm r_reinforce reinforce_baseline`).", ""]
    else:
        lines += ["| method | lr | test mean at nominal | last-window train mean | seeds at the cap (<= -0.95 cap) |",
                  "|---|---|---|---|---|"]
        for r in c2["rows"]:
            lines.append(f"| {r['method']} | {r['lr']:g} | {_fmt_ci(r['test_mean'])} | {_fmt_ci(r['train_last'])} | "
                         f"{r['failed_seeds']}/{r['seeds']} |")
        lines += ["", f"**{verdict_acrobot(c2)}**; CI: 95% bootstrap over each method's seeds.", ""]

    # claim 3
    lines += ["## Claim 3: risk-sensitive variants converge in fewer episodes", ""]
    for g in groups:
        c = claim_convergence(g)
        lines += [f"**{g['spec'].name}**: episodes until the {c['window']}-episode moving average of the training "
                  f"return reaches {c['threshold']:g} (never = counted as train_episodes + 1).", "",
                  "| beta | lr | episodes (seed mean) | median | seeds never | minus beta=0 (paired) | verdict | "
                  "minus beta=0 at the same lr |",
                  "|---|---|---|---|---|---|---|---|"]
        for r in c["rows"]:
            verdict = "reference" if r["beta"] == 0.0 else (
                "faster (supported)" if r.get("faster") else "slower (contradicted)" if r.get("slower")
                else "no significant difference (not supported)")
            diff = _fmt_ci(r["diff"], 0) if "diff" in r else "-"
            same = _fmt_ci(r["diff_same_lr"], 0) if "diff_same_lr" in r else "-"
            lines.append(f"| {r['beta']:g} | {r['lr']:g} | {_fmt_ci(r['episodes'], 0)} | {r['median']:.0f} | "
                         f"{r['never']}/{r['seeds']} | {diff} | {verdict} | {same} |")
        lines.append("")

    lines += ["## Figures", ""]
    for name, files in figures.items():
        for f in files:
            lines.append(f"![{name}]({f})")
        lines.append("")
    lines += ["Figure types: `tt` = per beta, mean and CVaR_0.1 / CVaR_0.9 across seeds of the "
              "moving-average training return, then the test episodes at the nominal length; `ll` = "
              "mean, CVaR_0.1, CVaR_0.9 of the pooled test returns vs pole length; `bb` = the same vs beta "
              "at three lengths.", ""]
    return "\n".join(lines)
