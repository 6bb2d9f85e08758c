"""The risk table `rsrl replay` and `rsrl watch` show: the evaluator's recorded RiskReport, checked
against the episodes its rows name, or recomputed from the bag's eval episodes."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, List, Optional, Tuple

from rsrl_common import markdown

ALPHAS = (0.1, 0.9)  # the paper's tails, as the evaluator reports them


@dataclass
class RiskTable:
    """The risk rows the replay shows, and where they come from.

    ``source`` is "report" (the last RiskReport the evaluator recorded in the bag: the numbers
    of its .json/.md files) or "recomputed" (no report in the bag: risk_summary over the
    replayed eval episodes). ``counted[length]`` lists the (run_id, env_id, episode) keys behind a row:
    the report's RiskRow.counted_* fields, or for a report without them (older bags) and for
    recomputed rows every finished eval episode at that length.
    """

    rows: List[dict]
    alphas: Tuple[float, ...]
    source: str
    counted: Dict[float, List[Tuple[int, int, int]]]
    counted_known: bool  # the report named its episodes
    algorithm: str = ""
    beta: float = math.nan
    check: str = ""  # the recomputation from the counted episodes, in words


def length_key(value: float) -> float:
    """A pole length as a dict key (RiskTable.counted, worst_episodes): rounded to 1e-9 m."""
    return round(float(value), 9)


def _eval_keys_by_length(contents) -> Dict[float, List[Tuple[int, int, int]]]:
    out: Dict[float, List[Tuple[int, int, int]]] = {}
    for ep in contents.episodes.values():
        # the evaluator counts summaries; an episode read as its summary alone (--episode) too
        if (ep.summary or {}).get("mode") != "eval" or not (ep.finished or not ep.steps):
            continue
        length = ep.pole_length if ep.pole_length is not None else ep.summary.get("pole_length")
        if length is None or math.isnan(float(length)):
            continue
        out.setdefault(length_key(length), []).append((ep.run_id, ep.env_id, ep.episode))
    return out


def recorded_return(contents, key) -> Optional[float]:
    """An episode's return: its summary's, else the sum of its rewards if it finished, else None."""
    ep = contents.episodes.get(key)
    if ep is None:
        return None
    if ep.summary and "episode_return" in ep.summary:
        return float(ep.summary["episode_return"])
    return float(sum(ep.rewards)) if ep.finished else None


def risk_table(contents) -> RiskTable:
    """The evaluator's own numbers when the bag holds a RiskReport, else a recomputation."""
    from rsrl_eval_node.risk_metrics import risk_summary

    all_eval = _eval_keys_by_length(contents)
    if contents.risk_reports:
        report = contents.risk_reports[-1]
        alphas = tuple(float(a) for a in report.get("alphas") or ALPHAS)
        rows = [dict(r) for r in report.get("rows") or []]
        named = bool(rows) and all(len(r.get("counted_episode") or ()) == int(r["num_episodes"])
                                   and len(r.get("counted_env_id") or ()) == int(r["num_episodes"])
                                   for r in rows)
        counted = {}
        for r in rows:
            k = length_key(r["pole_length"])
            runs = r.get("counted_run_id") or [0] * len(r["counted_episode"] or ())  # bags before run ids: run 0
            counted[k] = (list(zip(map(int, runs), map(int, r["counted_env_id"]), map(int, r["counted_episode"])))
                          if named else all_eval.get(k, []))
        table = RiskTable(rows=rows, alphas=alphas, source="report", counted=counted,
                          counted_known=named, algorithm=str(report.get("algorithm", "")),
                          beta=float(report.get("beta", math.nan)))
        # Recompute each row from the episodes it names: the bag must give the same numbers.
        worst = 0.0
        missing = 0
        for r in rows:
            rets = [recorded_return(contents, key) for key in counted[length_key(r["pole_length"])]]
            missing += sum(v is None for v in rets)
            rets = [v for v in rets if v is not None]
            if not rets:
                continue
            again = risk_summary(rets, alphas).as_risk_row(r["pole_length"])
            worst = max([worst, abs(again["mean"] - r["mean"])]
                        + [abs(a - b) for a, b in zip(again["cvar"], r["cvar"])])
        if named:
            table.check = (f"recomputed from the episodes each row names: largest difference "
                           f"{worst:.2g}" + (f"; {missing} named episode(s) not in the bag" if missing else ""))
        else:
            n_all = sum(len(v) for v in all_eval.values())
            table.check = (f"this report does not name its episodes (recorded before RiskRow."
                           f"counted_episode existed); the bag holds {n_all} finished eval "
                           f"episodes, the report counts {sum(int(r['num_episodes']) for r in rows)}")
        return table
    alphas = ALPHAS
    rows = [risk_summary([recorded_return(contents, k) for k in keys], alphas).as_risk_row(length)
            for length, keys in sorted(all_eval.items())]
    summaries = [e.summary for e in contents.finished_episodes("eval")]
    return RiskTable(rows=rows, alphas=alphas, source="recomputed", counted=all_eval,
                     counted_known=False,
                     algorithm=str(summaries[-1].get("algorithm", "")) if summaries else "",
                     beta=float(summaries[-1].get("beta", math.nan)) if summaries else math.nan,
                     check="no RiskReport in the bag: recomputed from every finished eval episode")


def worst_episodes(contents, table: RiskTable) -> Dict[float, Tuple[Tuple[int, int, int], float]]:
    """{pole length: ((run_id, env_id, episode), return)} of the lowest return among the counted episodes."""
    out = {}
    for length, keys in table.counted.items():
        scored = [(ret, key) for key in keys if (ret := recorded_return(contents, key)) is not None]
        if scored:
            ret, key = min(scored)
            out[length] = (key, ret)
    return out


def risk_markdown(table: RiskTable, worst: Dict[float, Tuple[Tuple[int, int, int], float]],
                  first_frames: Dict[Tuple[int, int, int], int], live: bool = False) -> str:
    """The risk table as markdown: the evaluator's numbers, then how to jump to the worst
    episodes (``live``: the latest report of a running evaluator, no episodes to jump to)."""
    alphas = table.alphas
    head = ["pole length [m]", "episodes", "mean", "std"] + [f"CVaR_{a:g}" for a in alphas] \
        + ([] if live else ["worst episode (return)", "frame"])
    body = []
    for r in table.rows:
        w = worst.get(length_key(r["pole_length"]))
        frame = first_frames.get(w[0]) if w else None
        body.append(
            [f"{r['pole_length']:.3f}", str(r["num_episodes"]), f"{r['mean']:.2f}", f"{r['std']:.2f}"]
            + [f"{v:.2f}" for v in r["cvar"]]
            + ([] if live else
               [f"{w[0][2]} ({w[1]:.0f})" + (f" env {w[0][1]}" if w and w[0][1] else "") if w else "-",
                str(frame) if frame is not None else "-"]))
    lines = markdown.table(head, body)
    if live:
        title = (f"**The evaluator's latest RiskReport** (live): {table.algorithm or '?'}, "
                 f"beta {table.beta:g}")
    elif table.source == "report":
        title = (f"**The evaluator's RiskReport** (the last one recorded in the bag, as in its "
                 f".json/.md report): {table.algorithm or '?'}, beta {table.beta:g}")
    else:
        title = "**Recomputed** from the replayed eval episodes (no RiskReport in the bag)"
    jump = [] if live else [
        "", "Jump to an episode: the worst one per length is listed by its `episode` number; on the "
            "`episode` timeline enter that number, on `frame` the frame given (its first step); "
            "or replay it alone with `rsrl replay BAG --episode N`."]
    out = [title, ""] + lines + ["", f"Check: {table.check}."] + jump + [
        "", "CVaR_a: mean of the worst a-fraction of the returns (lower tail, Acerbi-Tasche). "
            "VaR_a: " + "; ".join(f"{r['pole_length']:g} m " + "/".join(f"{v:g}" for v in r["value_at_risk"])
                                  for r in table.rows) + f" (a = {', '.join(f'{a:g}' for a in alphas)})."]
    return "\n".join(out) + "\n"
