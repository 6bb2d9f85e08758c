"""The risk table `rsrl replay` and `rsrl watch` show: the evaluator's recorded RiskReport, checked
against the episodes its rows name, or recomputed from the bag's eval episodes.

The rows are keyed by the physical parameter the evaluator swept (RiskReport.parameter_name:
"pole_length", or e.g. Pendulum's "m" or InvertedPendulum's "pole_mass"), labelled with its unit
("m [kg]"). Without a report, the parameter is the pole length if the eval episodes have one,
else the parameter (EnvStep.parameter_names) whose value differs between them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, List, Optional, Tuple

from rsrl_common import markdown

ALPHAS = (0.1, 0.9)  # the paper's tails, as the evaluator reports them
POLE_LENGTH = "pole_length"  # RiskReport.parameter_name of a pole length sweep (also "")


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
    counted: Dict[float, List[Tuple[int, int, int]]]  # keyed by value_key(the row's value)
    counted_known: bool  # the report named its episodes
    algorithm: str = ""
    beta: float = math.nan
    check: str = ""  # the recomputation from the counted episodes, in words
    parameter: str = POLE_LENGTH  # what the rows are keyed by (RiskReport.parameter_name)
    unit: str = "m"  # its SI unit ("" when dimensionless)

    @property
    def label(self) -> str:
        """The parameter with its unit: "pole length [m]", "m [kg]", "friction"."""
        return parameter_label(self.parameter, self.unit)

    def value(self, row: dict) -> float:
        """The row's value of the parameter (RiskRow.parameter_value, or pole_length)."""
        return row_value(row, self.parameter)

    def key(self, row: dict) -> float:
        return value_key(self.value(row))


def parameter_label(name: str, unit: str) -> str:
    """ "pole length [m]" for the pole length (as the tables always said), "m [kg]" for others."""
    shown = "pole length" if name == POLE_LENGTH else name
    return f"{shown} [{unit}]" if unit else shown


def parameter_unit(kind: str, name: str) -> str:
    """The SI unit of a parameter of an env kind (rsrl_common.env_spec), "m" for the pole length."""
    from rsrl_common.env_spec import ALL_ENV_SPECS

    spec = ALL_ENV_SPECS.get(kind)
    try:
        return spec.parameter(name).unit if spec is not None else ("m" if name == POLE_LENGTH else "")
    except (KeyError, ValueError):
        return "m" if name == POLE_LENGTH else ""


def format_value(value: float, unit: str) -> str:
    """A parameter value for captions and legends: "0.800 m", "5.02 kg"."""
    text = f"{value:.3f}" if abs(value) < 10 else f"{value:.4g}"
    return f"{text} {unit}" if unit else text


def row_value(row: dict, parameter: str) -> float:
    """A RiskRow's value of ``parameter``: its pole_length for the pole length, else its
    parameter_value (an older publisher's 0 with a finite pole_length reads as pole_length)."""
    if parameter == POLE_LENGTH:
        return float(row.get("pole_length", math.nan))
    value = row.get("parameter_value")
    if value is None or (float(value) == 0.0 and math.isfinite(float(row.get("pole_length", math.nan)))):
        return float(row.get("pole_length", math.nan))
    return float(value)


def value_key(value: float) -> float:
    """A parameter value as a dict key (RiskTable.counted, worst_episodes): rounded to 1e-9."""
    return round(float(value), 9)


length_key = value_key  # the name of the pole-length-only days


def episode_value(ep, parameter: str) -> float:
    """A recorded episode's value of ``parameter`` (NaN when the bag does not say)."""
    if parameter in (ep.parameters or {}):
        return float(ep.parameters[parameter])
    summary = ep.summary or {}
    names = list(summary.get("parameter_names") or [])
    if parameter in names and len(summary.get("parameter_values") or []) == len(names):
        return float(summary["parameter_values"][names.index(parameter)])
    if parameter == POLE_LENGTH:
        length = ep.pole_length if ep.pole_length is not None else summary.get("pole_length")
        return math.nan if length is None else float(length)
    return math.nan


def _counted_evals(contents) -> list:
    # the evaluator counts summaries; an episode read as its summary alone (--episode) too
    return [ep for ep in contents.episodes.values()
            if (ep.summary or {}).get("mode") == "eval" and (ep.finished or not ep.steps)]


def swept_parameter(contents) -> Tuple[str, str]:
    """(name, unit) of the parameter the risk rows are keyed by (module docstring)."""
    kind = next((ep.env_kind for ep in contents.episodes.values() if ep.env_kind), "")
    if contents.risk_reports:
        report = contents.risk_reports[-1]
        name = str(report.get("parameter_name") or "") or POLE_LENGTH
        unit = str(report.get("parameter_unit") or "")
        if not unit and (name == POLE_LENGTH or "parameter_unit" not in report):
            unit = parameter_unit(kind, name)  # an older publisher: no unit given
        return name, unit
    evals = _counted_evals(contents) or list(contents.episodes.values())

    def distinct(name: str) -> int:
        return len({v for ep in evals if not math.isnan(v := episode_value(ep, name))})

    names = list(dict.fromkeys(n for ep in evals for n in (ep.parameters or {})))
    varying = [n for n in [POLE_LENGTH] + names if distinct(n) > 1]
    if varying:
        name = varying[0]
    else:  # nothing varies: the pole length if there is one
        name = POLE_LENGTH if distinct(POLE_LENGTH) or not names else names[0]
    return name, "m" if name == POLE_LENGTH else parameter_unit(kind, name)


def _eval_keys_by_value(contents, parameter: str) -> Dict[float, List[Tuple[int, int, int]]]:
    out: Dict[float, List[Tuple[int, int, int]]] = {}
    for ep in _counted_evals(contents):
        value = episode_value(ep, parameter)
        if math.isnan(value):
            continue
        out.setdefault(value_key(value), []).append((ep.run_id, ep.env_id, ep.episode))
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

    parameter, unit = swept_parameter(contents)
    all_eval = _eval_keys_by_value(contents, parameter)
    if contents.risk_reports:
        report = contents.risk_reports[-1]
        alphas = tuple(float(a) for a in report.get("alphas") or ALPHAS)
        rows = [dict(r) for r in report.get("rows") or []]
        named = bool(rows) and all(len(r.get("counted_episode") or ()) == int(r["num_episodes"])
                                   and len(r.get("counted_env_id") or ()) == int(r["num_episodes"])
                                   for r in rows)
        counted = {}
        for r in rows:
            k = value_key(row_value(r, parameter))
            runs = r.get("counted_run_id") or [0] * len(r["counted_episode"] or ())  # bags before run ids: run 0
            counted[k] = (list(zip(map(int, runs), map(int, r["counted_env_id"]), map(int, r["counted_episode"])))
                          if named else all_eval.get(k, []))
        table = RiskTable(rows=rows, alphas=alphas, source="report", counted=counted,
                          counted_known=named, algorithm=str(report.get("algorithm", "")),
                          beta=float(report.get("beta", math.nan)), parameter=parameter, unit=unit)
        # Recompute each row from the episodes it names: the bag must give the same numbers.
        worst = 0.0
        missing = 0
        for r in rows:
            rets = [recorded_return(contents, key) for key in counted[table.key(r)]]
            missing += sum(v is None for v in rets)
            rets = [v for v in rets if v is not None]
            if not rets:
                continue
            again = risk_summary(rets, alphas).as_risk_row(r.get("pole_length", math.nan))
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
    rows = []
    for value, keys in sorted(all_eval.items()):
        row = risk_summary([recorded_return(contents, k) for k in keys], alphas).as_risk_row(
            value if parameter == POLE_LENGTH else math.nan)
        rows.append(dict(row, parameter_value=value))
    summaries = [e.summary for e in contents.finished_episodes("eval")]
    return RiskTable(rows=rows, alphas=alphas, source="recomputed", counted=all_eval,
                     counted_known=False,
                     algorithm=str(summaries[-1].get("algorithm", "")) if summaries else "",
                     beta=float(summaries[-1].get("beta", math.nan)) if summaries else math.nan,
                     check="no RiskReport in the bag: recomputed from every finished eval episode",
                     parameter=parameter, unit=unit)


def worst_episodes(contents, table: RiskTable) -> Dict[float, Tuple[Tuple[int, int, int], float]]:
    """{value_key(parameter value): ((run_id, env_id, episode), return)} of the lowest return
    among the counted episodes of each row."""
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
    head = [table.label, "episodes", "mean", "std"] + [f"CVaR_{a:g}" for a in alphas] \
        + ([] if live else ["worst episode (return)", "frame"])
    body = []
    for r in table.rows:
        w = worst.get(table.key(r))
        frame = first_frames.get(w[0]) if w else None
        body.append(
            [_cell(table.value(r)), str(r["num_episodes"]), f"{r['mean']:.2f}", f"{r['std']:.2f}"]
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
        "", f"Jump to an episode: the worst one per {table.label} is listed by its `episode` number; on the "
            "`episode` timeline enter that number, on `frame` the frame given (its first step); "
            "or replay it alone with `rsrl replay BAG --episode N`."]
    out = [title, ""] + lines + ["", f"Check: {table.check}."] + jump + [
        "", "CVaR_a: mean of the worst a-fraction of the returns (lower tail, Acerbi-Tasche). "
            "VaR_a: " + "; ".join(f"{_named(table, table.value(r))} " + "/".join(f"{v:g}" for v in r["value_at_risk"])
                                  for r in table.rows) + f" (a = {', '.join(f'{a:g}' for a in alphas)})."]
    return "\n".join(out) + "\n"


def _cell(value: float) -> str:
    return f"{value:.3f}" if abs(value) < 1000 else f"{value:.5g}"


def _named(table: RiskTable, value: float) -> str:
    """A row's value in words: "0.3 m" for the pole length, "m = 0.8 kg" for another parameter."""
    text = f"{value:g}" + (f" {table.unit}" if table.unit else "")
    return text if table.parameter == POLE_LENGTH else f"{table.parameter} = {text}"
