"""Do two runs of a preset reach the same verdicts? (e.g. the same preset with another --base-seed)

Every claim of the report is broken into its items -- claim 1: one (group, length, beta) pair;
claim 2: one method; claim 3: two per (group, beta); claim 4: one (group, beta) -- and each item gets a verdict in each run:
"supported", "contradicted" or "n.s." (no significant difference). An item *held* when both runs
give it the same verdict. An item only one run has (e.g. an lr of the grid the other did not run)
is listed as "only in one run" and counted in neither.

Claims 1, 3 and 4 are checked as the report states them (each beta at its own selected lr, the
paper's protocol, Holm-corrected as in the report; claim 3 as two items per beta: the failure
fraction and the median episode of the seeds that reach the threshold) and at every lr of the grid
(beta vs beta = 0, both at that lr; uncorrected 95 % CIs). The lr
selection is an argmax over lrs whose training returns often differ by 1-2, so another run can
pick other lrs and turn a difference of lrs into a difference of betas; at a fixed lr the
comparison isolates beta (and shows when its effect depends on the lr).

    rsrl sweep --report-only --out results/cartpole_r_ac --compare runs/cartpole_r_ac-seed100
writes results/cartpole_r_ac/verdict_check.md.
"""
from __future__ import annotations

import math
from typing import Any, Dict, List, Sequence, Tuple

import numpy as np

from rsrl_common import markdown

from . import inference
from .claims import (
    _ci,
    agents_at,
    claim_acrobot_reinforce,
    claim_convergence,
    claim_nominal,
    claim_robustness,
    episodes_to_threshold,
    seed_statistic,
)

Item = Tuple[str, str, str]   # (claim, group, what)


def _word(ci: Dict[str, float], above: str) -> str:
    """The verdict of a difference's CI: `above` when it lies above 0, the other word below 0."""
    below = "contradicted" if above == "supported" else "supported"
    if math.isnan(ci["low"]):
        return "n.s."
    return above if ci["low"] > 0 else below if ci["high"] < 0 else "n.s."


def _cvar_at_each_lr(g: Dict[str, Any], claim: str, what: str, r: Dict[str, Any]) -> Dict[Item, str]:
    """A CVaR_0.1 item (claims 1 and 4) at every lr of the grid: beta vs beta = 0 at the same lr."""
    li = g["spec"].test_lengths.index(r["pole_length"])
    out: Dict[Item, str] = {}
    for lr in g["spec"].lrs:
        c0 = seed_statistic(g, agents_at(g, 0.0, lr), li, "cvar_0.1")
        cb = seed_statistic(g, agents_at(g, r["beta"], lr), li, "cvar_0.1")
        out[(claim, g["spec"].name, f"{what}, lr {lr:g}")] = _word(_ci(cb - c0), above="supported")
    return out


def item_verdicts(groups: Sequence[Dict[str, Any]]) -> Dict[Item, str]:
    out: Dict[Item, str] = {}
    for g in groups:
        name = g["spec"].name
        c1 = claim_robustness(g)
        for r in c1.get("rows", []) if c1["measured"] else []:
            spec = g["spec"]
            value = r["pole_length"]   # the swept value (a length, a mass, ...)
            at = f"l={value:g}" if spec.sweep_parameter == "pole_length" else spec.value_text(value)
            what = f"{at}, beta={r['beta']:g}"
            out[("1 robustness", name, what)] = r["verdict"]
            out.update(_cvar_at_each_lr(g, "1 robustness", what, r))
        c4 = claim_nominal(g)
        for r in c4.get("rows", []) if c4["measured"] else []:
            what = f"beta={r['beta']:g}"
            out[("4 nominal", name, what)] = r["verdict"]
            out.update(_cvar_at_each_lr(g, "4 nominal", what, r))
        for r in claim_convergence(g)["rows"]:
            if r["beta"] != 0.0 and "failure_diff" in r:
                out[("3 convergence", name, f"beta={r['beta']:g}, failures")] = r["failure_verdict"]
                out[("3 convergence", name, f"beta={r['beta']:g}, median episode")] = r["speed_verdict"]
                spec = g["spec"]
                N = r["horizon"]      # the budget both betas had (OAC may train longer)
                for lr in spec.lrs:
                    e0, eb = (episodes_to_threshold(g["train_returns"][agents_at(g, beta, lr)][:, :N], spec.threshold,
                                                    spec.moving_average) for beta in (0.0, r["beta"]))
                    n = min(len(e0), len(eb))
                    fail = inference.mean_difference((eb[:n] > N).astype(float) - (e0[:n] > N).astype(float))
                    speed = inference.two_sample_difference(eb[eb <= N], e0[e0 <= N], statistic=np.median)
                    out[("3 convergence", name, f"beta={r['beta']:g}, failures, lr {lr:g}")] = _word(
                        fail, above="contradicted")
                    out[("3 convergence", name, f"beta={r['beta']:g}, median episode, lr {lr:g}")] = _word(
                        speed, above="contradicted")
    c2 = claim_acrobot_reinforce(groups)
    if c2["measured"] and "difference" in c2:
        d = c2["difference"]
        counts = ", ".join(f"{r['failed_seeds']}/{r['seeds']}" for r in c2["rows"])
        verdict = "supported" if d["supported"] else "contradicted" if d["contradicted"] else "n.s."
        out[("2 acrobot", "acrobot", "REINFORCE fails on more seeds than REINFORCE + baseline")] = (
            f"{verdict} ({counts} failed)")
    return out


def _verdict(v):
    """"supported (15/20, 5/20 failed)" -> "supported": the counts are shown, not compared."""
    return None if v is None else v.split(" (")[0]


def _at_fixed_lr(item: Item) -> bool:
    return ", lr " in item[2]


def _held_line(a: Dict[Item, str], b: Dict[Item, str]) -> str:
    items = sorted(set(a) & set(b))
    parts = []
    for label, keep in (("at the selected lrs (as the report states them)", lambda i: not _at_fixed_lr(i)),
                        ("at a fixed lr (beta vs beta = 0 at each lr of the grid)", _at_fixed_lr)):
        chosen = [i for i in items if keep(i)]
        if chosen:
            held = sum(_verdict(a.get(i)) == _verdict(b.get(i)) for i in chosen)
            parts.append(f"{held} of {len(chosen)} items {label} ({100 * held / len(chosen):.0f} %)")
    return "; ".join(parts)


def _held_cell(a: Dict[Item, str], b: Dict[Item, str], item: Item) -> str:
    if item not in a or item not in b:
        return "only in one run"
    return "yes" if _verdict(a[item]) == _verdict(b[item]) else "**no**"


def check_markdown(main: Sequence[Dict[str, Any]], check: Sequence[Dict[str, Any]],
                   main_label: str, check_label: str) -> str:
    """One run's verdicts against another's (see the module docstring)."""
    return check_markdown_many(main, [(check, check_label)], main_label)


def check_markdown_many(main: Sequence[Dict[str, Any]], checks: Sequence[Tuple[Sequence[Dict[str, Any]], str]],
                        main_label: str) -> str:
    """verdict_check.md: one section per other run (e.g. a second base seed, the previous committed run)."""
    a = item_verdicts(main)
    lines: List[str] = [f"# Verdict check: {main_label}", "",
                        "An item held when both runs give it the same verdict. Claim 1: per (length, beta) pair; "
                        "claim 3: per beta, its failure fraction and its median episode; claim 4: per beta at the nominal "
                        "length; each at the selected lrs, as "
                        "the report states it, and at every lr of the grid, which takes the lr selection out; claim 2: "
                        "the difference in failed seeds without vs with a baseline, its counts shown for reference.", ""]
    for check, check_label in checks:
        b = item_verdicts(check)
        items, both = sorted(set(a) | set(b)), set(a) & set(b)
        held = [i for i in both if _verdict(a[i]) == _verdict(b[i])]
        alone = len(items) - len(both)
        lines += [f"## {main_label} vs {check_label}", "",
                  f"{len(held)} of {len(both)} claim items reach the same verdict in both runs: "
                  f"{_held_line(a, b)}."
                  + (f" {alone} item(s) only in one run (not counted)." if alone else ""), ""]
        lines += markdown.table(["claim", "group", "item", main_label, check_label, "held"],
                                [[i[0], i[1], i[2], a.get(i, '-'), b.get(i, '-'), _held_cell(a, b, i)]
                                 for i in items])
        lines.append("")
    return "\n".join(lines)
