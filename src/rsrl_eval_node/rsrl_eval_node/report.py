"""Risk reports as JSON, CSV and a Markdown table, written atomically. Pure Python, no rclpy.

::

    report = build_report({0.3: [12.0, 30.0, 30.0], 0.5: [30.0]}, alphas=(0.1, 0.9),
                          algorithm="r_reinforce", beta=-0.01)
    print(to_markdown(report))                   # the table the evaluator logs
    write_report_files(report, "bags/rsrl_20250101-120000_000000.mcap")
    # -> bags/rsrl_....json, .csv, .md beside the bag (each: write a temp file, os.replace)

One row per pole length (or per value of the physical parameter a sweep names, e.g.
``build_report(..., parameter="m", unit="kg")``: Pendulum's mass), sorted by value; every row holds the
:class:`rsrl_eval_node.risk_metrics.RiskSummary` of that length's returns (n, mean, std ddof 1,
VaR_a, CVaR_a Acerbi-Tasche, and the paper's estimator E[R | R <= VaR_a] at each alpha).
Field names follow rsrl_msgs/msg/RiskRow; :func:`risk_report_fields` gives the fields of an
rsrl_msgs/msg/RiskReport as plain Python for the node to copy into the message.

A pole-length report is written exactly as before the other parameters came. A report keyed by
another parameter labels it with its unit: the Markdown column and caption ("m [kg]"), the CSV
column, and in JSON "parameter_name"/"parameter_unit" with a "parameter_value" per row (its
rows have no "pole_length": they did not sweep one).
"""
from __future__ import annotations

import csv
import io
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, Mapping, Optional, Sequence, Tuple, Union

from rsrl_common import markdown
from rsrl_common.atomic_file import atomic_write_text

from .risk_metrics import RiskSummary, risk_summary

PathLike = Union[str, os.PathLike]
EpisodeKey = Tuple[int, ...]  # (run_id, env_id, episode); (env_id, episode) in old reports

REPORT_SUFFIXES = (".json", ".csv", ".md")
MARKDOWN_NOTE = ("CVaR_a: mean of the worst a-fraction of the returns (Acerbi-Tasche, ties at VaR_a "
                 "weighted fractionally); mean(R<=VaR_a): the paper's estimator E[R | R <= VaR_a].")


POLE_LENGTH = "pole_length"


@dataclass(frozen=True)
class ReportRow:
    """The risk metrics of the returns at one pole length (and which episodes they came from).

    In a report keyed by another parameter (Report.parameter), ``pole_length`` holds that
    parameter's value (``value`` names it so)."""

    pole_length: float
    summary: RiskSummary
    episodes: Tuple[EpisodeKey, ...] = ()

    @property
    def value(self) -> float:
        """The value of the report's parameter the row's episodes ran with."""
        return self.pole_length


@dataclass(frozen=True)
class Report:
    """Rows sorted by pole length (by the value of ``parameter``, in ``unit``); ``info`` holds
    extra JSON fields (bag path, sweep state...)."""

    alphas: Tuple[float, ...]
    rows: Tuple[ReportRow, ...]
    algorithm: str = ""
    beta: float = 0.0
    info: Mapping[str, Any] = field(default_factory=dict)
    parameter: str = POLE_LENGTH
    unit: str = "m"

    @property
    def by_pole_length(self) -> bool:
        return self.parameter == POLE_LENGTH

    @property
    def parameter_label(self) -> str:
        """The parameter with its unit, e.g. "m [kg]" ("friction" when dimensionless)."""
        return f"{self.parameter} [{self.unit}]" if self.unit else self.parameter

    @property
    def num_episodes(self) -> int:
        return sum(row.summary.n for row in self.rows)


def build_report(
    returns_by_length: Mapping[float, Sequence[float]],
    alphas: Sequence[float] = (0.1, 0.9),
    *,
    algorithm: str = "",
    beta: float = 0.0,
    episodes_by_length: Optional[Mapping[float, Sequence[EpisodeKey]]] = None,
    info: Optional[Mapping[str, Any]] = None,
    parameter: str = POLE_LENGTH,
    unit: str = "m",
) -> Report:
    """A report with one row per pole length that has at least one return (per value of
    ``parameter``, in ``unit``, if it names another physical parameter).

    ``episodes_by_length`` (same keys) names the (run_id, env_id, episode) behind each return, for
    traceability from a row back to the bag. Invalid returns or alphas raise ValueError
    (risk_metrics' checks).
    """
    alphas = tuple(float(a) for a in alphas)
    rows = []
    for length in sorted(returns_by_length):
        returns = list(returns_by_length[length])
        if not returns:
            continue
        episodes = tuple(tuple(int(v) for v in key) for key in (episodes_by_length or {}).get(length, ()))
        rows.append(ReportRow(float(length), risk_summary(returns, alphas), episodes))
    return Report(alphas=alphas, rows=tuple(rows), algorithm=str(algorithm), beta=float(beta),
                  info=dict(info or {}), parameter=str(parameter), unit=str(unit))


# ----------------------------------------------------------------------------- formats
def _risk_row(report: Report, row: ReportRow) -> Dict[str, Any]:
    if report.by_pole_length:
        return row.summary.as_risk_row(row.pole_length)
    fields = row.summary.as_risk_row(math.nan)   # not a pole-length row
    fields["parameter_value"] = float(row.value)
    return fields


def risk_report_fields(report: Report) -> Dict[str, Any]:
    """The fields of an rsrl_msgs/msg/RiskReport (without header); rows as RiskRow field dicts.
    A report keyed by another parameter than pole_length also gives parameter_name,
    parameter_unit and each row's parameter_value (its pole_length NaN)."""
    fields: Dict[str, Any] = {
        "algorithm": report.algorithm,
        "beta": report.beta,
        "alphas": list(report.alphas),
        "rows": [_risk_row(report, row) for row in report.rows],
    }
    if not report.by_pole_length:
        fields["parameter_name"], fields["parameter_unit"] = report.parameter, report.unit
    return fields


def to_json_dict(report: Report) -> Dict[str, Any]:
    """JSON-ready: the RiskReport fields, each row with its episodes, then ``info``'s entries
    (a row keyed by another parameter has parameter_value and no pole_length)."""
    out = risk_report_fields(report)
    for row_dict, row in zip(out["rows"], report.rows):
        if not report.by_pole_length:
            del row_dict["pole_length"]
        row_dict["episodes"] = [list(key) for key in row.episodes]
    out["num_episodes"] = report.num_episodes
    for key, value in report.info.items():
        out.setdefault(key, value)
    return out


def to_json(report: Report) -> str:
    # allow_nan=False: a NaN would make the file unreadable for strict JSON parsers.
    return json.dumps(to_json_dict(report), indent=2, allow_nan=False) + "\n"


def _alpha_label(alpha: float) -> str:
    return f"{alpha:g}"


def csv_header(alphas: Sequence[float], parameter_label: str = POLE_LENGTH) -> list:
    labels = [_alpha_label(a) for a in alphas]
    return (["algorithm", "beta", parameter_label, "num_episodes", "mean", "std"]
            + [f"var_{a}" for a in labels] + [f"cvar_{a}" for a in labels]
            + [f"cvar_conditional_mean_{a}" for a in labels])


def to_csv(report: Report) -> str:
    """One line per row, full precision (Python's shortest round-trip float repr)."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(csv_header(report.alphas, POLE_LENGTH if report.by_pole_length else report.parameter_label))
    for row in report.rows:
        r = row.summary.as_risk_row(row.value)
        writer.writerow([report.algorithm, repr(report.beta), repr(r["pole_length"]),
                         r["num_episodes"], repr(r["mean"]), repr(r["std"])]
                        + [repr(v) for v in r["value_at_risk"]] + [repr(v) for v in r["cvar"]]
                        + [repr(v) for v in r["cvar_conditional_mean"]])
    return buffer.getvalue()


def markdown_header(alphas: Sequence[float], parameter_label: str = "pole length") -> list:
    labels = [_alpha_label(a) for a in alphas]
    return ([parameter_label, "n", "mean", "std"] + [f"VaR_{a}" for a in labels]
            + [f"CVaR_{a}" for a in labels] + [f"mean(R<=VaR_{a})" for a in labels])


def _number(value: float) -> str:
    return f"{value:.2f}" if math.isfinite(value) else str(value)


def to_markdown(report: Report) -> str:
    """A Markdown table whose columns line up in a terminal (numbers right-aligned).

    CVaR_a is the Acerbi-Tasche CVaR; mean(R<=VaR_a) is the paper's conditional-mean estimator
    E[R | R <= VaR_a] (a "|" would split a Markdown cell). A caption line names the algorithm,
    beta and the episode count; a note under the table says what the columns are.
    """
    label = "pole length" if report.by_pole_length else report.parameter_label
    header = markdown_header(report.alphas, label)
    body = []
    for row in report.rows:
        r = row.summary.as_risk_row(row.value)
        body.append([f"{r['pole_length']:g}", str(r["num_episodes"]), _number(r["mean"]),
                     _number(r["std"])]
                    + [_number(v) for v in r["value_at_risk"]] + [_number(v) for v in r["cvar"]]
                    + [_number(v) for v in r["cvar_conditional_mean"]])
    caption = (f"Evaluation returns by {label}: {report.num_episodes} episodes"
               + (f", algorithm {report.algorithm}" if report.algorithm else "")
               + f", beta {report.beta:g}")
    lines = [caption, ""] + markdown.table(header, body, aligned=True)
    lines.append("")
    lines.append("(no evaluation episodes yet)" if not body else MARKDOWN_NOTE)
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- files
def report_paths(stem: PathLike, label: Optional[str] = None) -> Dict[str, Path]:
    """{'json': <stem>.json, 'csv': <stem>.csv, 'md': <stem>.md}; a suffix on ``stem`` is replaced.

    With ``label`` (e.g. ``sweep-2``): <stem>.<label>.json etc., so each sweep's report has a
    name of its own beside the cumulative one.
    """
    base = Path(stem)
    if label is None:
        return {suffix[1:]: base.with_suffix(suffix) for suffix in REPORT_SUFFIXES}
    if not label or any(c in label for c in "/\\") or label.startswith("."):
        raise ValueError(f"a report label must be a plain name such as 'sweep-1', got {label!r}")
    stem_name = base.with_suffix("").name
    return {suffix[1:]: base.with_name(f"{stem_name}.{label}{suffix}") for suffix in REPORT_SUFFIXES}


def write_report_files(report: Report, stem: PathLike, label: Optional[str] = None) -> Dict[str, Path]:
    """Write the JSON, CSV and Markdown files of ``report`` beside ``stem`` (e.g. the bag path).

    The files get the mode a plain open() would give them under the process umask (as the bag
    has), not the 0600 of a temporary file.
    """
    paths = report_paths(stem, label)
    atomic_write_text(paths["json"], to_json(report))
    atomic_write_text(paths["csv"], to_csv(report))
    atomic_write_text(paths["md"], to_markdown(report))
    return paths
