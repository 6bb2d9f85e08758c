"""`rsrl replay BAG`: turn an rsrl MCAP bag into a Rerun recording with a ready layout.

::

    rsrl replay bags/rsrl_20250101-120000_000000.mcap              # writes ...000000.rrd beside it
    rsrl replay BAG -o run.rrd                                       # headless: just the file
    rsrl replay BAG --spawn                                          # + the native viewer
    rsrl replay BAG --web                                            # + the web viewer, localhost only
    rsrl replay BAG --episode 3 7 --env-id 0 --mode eval --topics /env_step /episode_summary

What the recording holds (entity paths; the blueprint lays them out):

* ``/system/env_<i>/...``: the system as gymnasium draws it, in metres (rsrl_bringup.drawing):
  CartPole ``track``, ``cart`` (box), ``pole`` (2 x the recorded half length, from the axle),
  ``axle``; Acrobot ``goal`` line, ``links`` (link 1 = the recorded LINK_LENGTH_1, link 2 = 1 m),
  ``joints``. One row per recorded step.
* ``/plots/env_<i>/reward``, ``/return`` (return so far in the episode), ``/action``.
* ``/returns/<mode>/<pole length>``: one point per episode, one series (colour) per pole length.
* ``/risk/...``: mean, CVaR_0.1 and CVaR_0.9 of the evaluation returns against pole length
  (``/risk/bars/*`` bar charts, ``/risk/curves/*`` series on the ``pole_length_mm`` timeline) and
  ``/risk/table`` (markdown; a recorded RiskReport is shown beside the recomputed one).
* ``/info``: what was replayed, and what was missing or cut off.

Timelines: ``frame`` (the replayed EnvStep messages in recorded order: play this one),
``step`` (step within the episode: use it with one episode selected), ``episode``,
``bag_time`` (recording time) and ``pole_length_mm`` (the risk curves only).

A bag whose writer was killed has no MCAP summary: Rerun's own MCAP loader refuses it, but this
command reads it with rsrl_eval_node.bag_reader up to the cut and says so (``--recover`` also
writes a finished copy of the bag that ``rerun BAG`` opens).
"""
from __future__ import annotations

import argparse
import math
import os
import signal
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from . import drawing

APPLICATION_ID = "rsrl_replay"
ALPHAS = (0.1, 0.9)  # the paper's tails, as the evaluator reports them
MAX_SYSTEM_VIEWS = 4  # one drawing per environment, up to this many (all are recorded)
MAX_LENGTH_GROUPS = 12  # more distinct pole lengths than this are binned for the returns plot
RENDER_FPS = {"CartPole": 50, "Acrobot": 15}  # gymnasium's metadata["render_fps"]

# gymnasium's colours
CART_COLOUR = (0, 0, 0)
POLE_COLOUR = (202, 152, 101)
AXLE_COLOUR = (129, 132, 203)
LINK_COLOUR = (0, 204, 204)
JOINT_COLOUR = (204, 204, 0)
RISK_COLOURS = {"mean": (31, 119, 180), "cvar_0.9": (44, 160, 44), "cvar_0.1": (214, 39, 40)}


class ReplayError(Exception):
    """Bad input: printed as one line, exit code 2."""


# ----------------------------------------------------------------------------- command line
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", type=Path, help="an rsrl MCAP bag (bags/<run>.mcap)")
    parser.add_argument("-o", "--output", type=Path, default=None,
                        help="the .rrd file to write (default: the bag's name with .rrd); "
                             "alone it only writes the file (headless)")
    parser.add_argument("--spawn", action="store_true",
                        help="open the native Rerun viewer on the recording")
    parser.add_argument("--web", action="store_true",
                        help="serve the Rerun web viewer on 127.0.0.1 until Ctrl-C")
    parser.add_argument("--web-port", type=int, default=9090,
                        help="HTTP port of the web viewer (default 9090; 0 picks a free one)")
    parser.add_argument("--grpc-port", type=int, default=9876,
                        help="gRPC port the viewer serves the recording on (default 9876)")
    parser.add_argument("--episode", type=int, nargs="+", action="extend", metavar="N",
                        help="replay only these episode numbers (EnvStep.episode)")
    parser.add_argument("--env-id", type=int, action="append", metavar="I",
                        help="replay only this environment (repeatable)")
    parser.add_argument("--mode", choices=("train", "eval"), default=None,
                        help="replay only episodes whose EpisodeSummary has this mode")
    parser.add_argument("--topics", nargs="+", metavar="TOPIC",
                        help="read only these bag topics (e.g. /env_step /episode_summary); "
                             "the parts of the layout that need the others are left out")
    parser.add_argument("--recover", action="store_true",
                        help="for a truncated bag, also write <bag>.recovered.mcap, a finished "
                             "copy that `rerun BAG` can open")


def main(args: argparse.Namespace) -> int:
    try:
        return _run(args)
    except ReplayError as exc:
        print(f"rsrl replay: error: {exc}", file=sys.stderr)
        return 2


# ----------------------------------------------------------------------------- episodes
@dataclass
class EpisodeTrack:
    """One episode as it is drawn: deduplicated, in step order."""

    env_id: int
    episode: int
    kind: str
    pole_length: float
    mode: str  # "train", "eval" or "" (no summary recorded)
    steps: np.ndarray  # int64 [T]
    observations: np.ndarray  # float64 [T, D]
    rewards: np.ndarray  # float64 [T]
    log_times_ns: np.ndarray  # int64 [T]
    actions: np.ndarray  # float64 [T], NaN where no (applied) action was recorded
    finished: bool
    episode_return: float
    frames: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    run_id: int = 0  # the env node's run (rsrl_common.run_id); episode counters restart per run

    @property
    def key(self) -> Tuple[int, int, int]:
        return self.run_id, self.env_id, self.episode


def episode_track(ep) -> EpisodeTrack:
    """An EpisodeTrack from a bag_reader EpisodeRecord.

    A step published twice (the env node's resend_period republishes an unanswered step) is kept
    once, at its first recording; likewise the first action recorded for a step, which is the
    one a lockstep environment applies. The action recorded for the last step of a finished
    episode is left out: the environment ignores it (next-step autoreset).
    """
    first: Dict[int, int] = {}
    for i, s in enumerate(ep.steps):
        first.setdefault(int(s), i)
    order = [first[s] for s in sorted(first)]
    steps = np.array(sorted(first), dtype=np.int64)
    dim = max((len(o) for o in ep.observations), default=0)
    obs = np.array([ep.observations[i] for i in order], dtype=np.float64).reshape(len(order), dim)
    rewards = np.array([ep.rewards[i] for i in order], dtype=np.float64)
    times = np.array([ep.step_log_times_ns[i] for i in order], dtype=np.int64)
    applied: Dict[int, int] = {}
    for s, a in zip(ep.action_steps, ep.actions):
        applied.setdefault(int(s), int(a))
    last = int(steps[-1]) if len(steps) else -1
    actions = np.array([applied.get(int(s), math.nan) if not (ep.finished and s == last)
                        else math.nan for s in steps], dtype=np.float64)
    summary = ep.summary or {}
    kind = ep.env_kind or {4: "CartPole", 6: "Acrobot"}.get(dim, "")
    length = ep.pole_length if ep.pole_length is not None else summary.get("pole_length", math.nan)
    ret = float(summary["episode_return"]) if "episode_return" in summary else float(rewards.sum())
    return EpisodeTrack(
        env_id=ep.env_id, episode=ep.episode, kind=kind, pole_length=float(length),
        mode=str(summary.get("mode", "")), steps=steps, observations=obs, rewards=rewards,
        log_times_ns=times, actions=actions, finished=ep.finished, episode_return=ret,
        run_id=ep.run_id)


def select_episodes(contents, episodes: Optional[Sequence[int]], env_ids: Optional[Sequence[int]],
                    mode: Optional[str]) -> List:
    """The EpisodeRecords chosen by the flags, in bag order; ReplayError names what is missing."""
    records = list(contents.episodes.values())
    if not records:
        raise ReplayError(f"{contents.path!r} holds no episodes (no EnvStep or EpisodeSummary "
                          "messages were read)")
    if env_ids:
        known = sorted({r.env_id for r in records})
        missing = sorted(set(env_ids) - set(known))
        if missing:
            raise ReplayError(f"env id {', '.join(map(str, missing))} not in the bag "
                              f"(env ids: {_ranges(known)})")
        records = [r for r in records if r.env_id in set(env_ids)]
    if mode:
        records = [r for r in records if (r.summary or {}).get("mode") == mode]
        if not records:
            raise ReplayError(f"no {mode} episodes in the bag (selected envs)")
    if episodes:
        known = sorted({r.episode for r in records})
        missing = sorted(set(episodes) - set(known))
        if missing:
            raise ReplayError(f"episode {', '.join(map(str, missing))} not in the bag "
                              f"(episodes of the selection: {_ranges(known)})")
        records = [r for r in records if r.episode in set(episodes)]
    return records


def assign_frames(tracks: Sequence[EpisodeTrack]) -> int:
    """Number the replayed EnvStep messages in recorded order (the ``frame`` timeline).

    The environments of one EnvStep share its log time, hence a frame; episodes left out by
    the selection leave no gaps. Returns the number of frames.
    """
    all_times = np.unique(np.concatenate([t.log_times_ns for t in tracks] or [np.zeros(0, np.int64)]))
    for t in tracks:
        t.frames = np.searchsorted(all_times, t.log_times_ns).astype(np.int64)
    return int(len(all_times))


# ----------------------------------------------------------------------------- risk
def risk_rows(contents, records) -> Tuple[List[dict], Tuple[float, ...]]:
    """RiskRow dicts recomputed from the selected eval episodes (risk_summary), and the alphas."""
    from rsrl_eval_node.bag_reader import BagContents
    from rsrl_eval_node.risk_metrics import risk_summary

    alphas = tuple(contents.risk_reports[-1].get("alphas") or ALPHAS) if contents.risk_reports else ALPHAS
    subset = BagContents(path=contents.path, episodes={(r.env_id, r.episode): r for r in records})
    groups = subset.returns_by_pole_length("eval")
    rows = [risk_summary(rets, alphas).as_risk_row(length) for length, rets in groups.items()
            if not math.isnan(length)]
    return rows, alphas


def risk_markdown(rows: List[dict], alphas: Sequence[float], recorded: Optional[dict]) -> str:
    """The risk table(s) as markdown."""
    def table(rows_: List[dict], alphas_: Sequence[float]) -> List[str]:
        head = ["pole length [m]", "episodes", "mean", "std"] + [f"CVaR_{a:g}" for a in alphas_] \
            + [f"VaR_{a:g}" for a in alphas_]
        out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for r in rows_:
            cells = [f"{r['pole_length']:.3f}", str(r["num_episodes"]), f"{r['mean']:.2f}",
                     f"{r['std']:.2f}"] + [f"{v:.2f}" for v in r["cvar"]] \
                + [f"{v:.2f}" for v in r["value_at_risk"]]
            out.append("| " + " | ".join(cells) + " |")
        return out

    lines = ["# Risk of the evaluation returns", ""]
    if rows:
        lines += ["Recomputed from the replayed eval episodes (rsrl_eval_node.risk_metrics; CVaR is "
                  "the lower tail, Acerbi-Tasche):", ""] + table(rows, alphas)
    else:
        lines += ["No finished eval episodes in the replayed selection."]
    if recorded:
        lines += ["", f"Last RiskReport recorded by the evaluator (algorithm "
                      f"{recorded.get('algorithm', '?')}, beta {recorded.get('beta', float('nan')):g}):",
                  ""] + table(recorded.get("rows") or [], recorded.get("alphas") or ALPHAS)
    return "\n".join(lines) + "\n"


def _risk_key(alpha: float) -> str:
    return f"cvar_{alpha:g}"


# ----------------------------------------------------------------------------- logging
@dataclass
class StepRows:
    """The steps of all replayed episodes of one environment, concatenated (one send per entity:
    Rerun stores every send as a chunk of its own, with its own schema)."""

    env_id: int
    kind: str
    episodes: np.ndarray  # int64 [R]
    steps: np.ndarray
    frames: np.ndarray
    log_times_ns: np.ndarray
    observations: np.ndarray  # [R, D]
    rewards: np.ndarray
    returns_so_far: np.ndarray
    actions: np.ndarray  # NaN: none applied
    pole_lengths: np.ndarray
    captions: List[str]


def step_rows(tracks: Sequence[EpisodeTrack]) -> StepRows:
    """Concatenate the tracks (all of one environment) in the given order."""
    def cat(get, dtype=None):
        return np.concatenate([np.asarray(get(t), dtype=dtype) for t in tracks])

    captions = []
    for t in tracks:
        unit = "half length" if t.kind == "CartPole" else "link 1"
        mode = f" ({t.mode})" if t.mode else ""
        captions += [f"episode {t.episode}{mode} · step {s} · {unit} {t.pole_length:.3f} m"
                     for s in t.steps]
    return StepRows(
        env_id=tracks[0].env_id, kind=tracks[0].kind,
        episodes=cat(lambda t: np.full(len(t.steps), t.episode), np.int64),
        steps=cat(lambda t: t.steps, np.int64), frames=cat(lambda t: t.frames, np.int64),
        log_times_ns=cat(lambda t: t.log_times_ns, np.int64),
        observations=np.concatenate([t.observations for t in tracks], axis=0),
        rewards=cat(lambda t: t.rewards, np.float64),
        returns_so_far=cat(lambda t: np.cumsum(t.rewards), np.float64),
        actions=cat(lambda t: t.actions, np.float64),
        pole_lengths=cat(lambda t: np.full(len(t.steps), t.pole_length), np.float64),
        captions=captions)


def _time_columns(rr, rows: StepRows, mask: Optional[np.ndarray] = None) -> list:
    """The four timelines of each step row (``mask`` picks a subset of the rows)."""
    keep = slice(None) if mask is None else mask
    return [
        rr.TimeColumn("frame", sequence=rows.frames[keep]),
        rr.TimeColumn("step", sequence=rows.steps[keep]),
        rr.TimeColumn("episode", sequence=rows.episodes[keep]),
        rr.TimeColumn("bag_time", timestamp=rows.log_times_ns[keep].astype("datetime64[ns]")),
    ]


def log_static_scene(rec, rr, env_id: int, kind: str) -> None:
    """The parts of the drawing that never move, and the styles of the moving ones."""
    root = f"/system/env_{env_id}"
    if kind == "CartPole":
        w = drawing.TRACK_HALF_WIDTH
        rec.log(f"{root}/track", rr.LineStrips2D([[[-w, 0.0], [w, 0.0]]], colors=[(0, 0, 0)],
                                                 radii=0.005), static=True)
        rec.log(f"{root}/cart", rr.Boxes2D.from_fields(
            half_sizes=[[drawing.CART_WIDTH / 2, drawing.CART_HEIGHT / 2]],
            colors=[CART_COLOUR], show_labels=True), static=True)
        rec.log(f"{root}/pole", rr.LineStrips2D.from_fields(
            radii=[drawing.POLE_WIDTH / 2], colors=[POLE_COLOUR]), static=True)
        rec.log(f"{root}/axle", rr.Points2D.from_fields(
            radii=[drawing.POLE_WIDTH / 2], colors=[AXLE_COLOUR]), static=True)
    elif kind == "Acrobot":
        w = drawing.ACROBOT_GOAL_HALF_WIDTH
        h = drawing.ACROBOT_GOAL_HEIGHT
        rec.log(f"{root}/goal", rr.LineStrips2D([[[-w, h], [w, h]]], colors=[(0, 0, 0)],
                                                radii=0.01), static=True)
        rec.log(f"{root}/links", rr.LineStrips2D.from_fields(
            radii=[drawing.ACROBOT_LINK_WIDTH / 2], colors=[LINK_COLOUR], show_labels=True),
            static=True)
        rec.log(f"{root}/joints", rr.Points2D.from_fields(
            radii=[drawing.ACROBOT_JOINT_RADIUS], colors=[JOINT_COLOUR]), static=True)


def log_system(rec, rr, rows: StepRows) -> None:
    """One drawing per recorded step."""
    root = f"/system/env_{rows.env_id}"
    times = _time_columns(rr, rows)
    if rows.kind == "CartPole":
        x, theta = drawing.cartpole_state(rows.observations)
        centre, pivot, tip = drawing.cartpole_points(x, theta, rows.pole_lengths)
        rec.send_columns(f"{root}/cart", indexes=times,
                         columns=rr.Boxes2D.columns(centers=centre, labels=rows.captions))
        rec.send_columns(f"{root}/pole", indexes=times,
                         columns=rr.LineStrips2D.columns(strips=np.stack([pivot, tip], axis=1)))
        rec.send_columns(f"{root}/axle", indexes=times, columns=rr.Points2D.columns(positions=pivot))
    elif rows.kind == "Acrobot":
        t1, t2 = drawing.acrobot_angles(rows.observations)
        base, elbow, tip = drawing.acrobot_points(t1, t2, rows.pole_lengths)
        rec.send_columns(f"{root}/links", indexes=times, columns=rr.LineStrips2D.columns(
            strips=np.stack([base, elbow, tip], axis=1), labels=rows.captions))
        rec.send_columns(f"{root}/joints", indexes=times, columns=rr.Points2D.columns(
            positions=np.stack([base, elbow], axis=1).reshape(-1, 2)).partition([2] * len(base)))


def log_plots(rec, rr, rows: StepRows, with_actions: bool) -> None:
    """Reward, return so far and (if recorded) action against the step."""
    root = f"/plots/env_{rows.env_id}"
    times = _time_columns(rr, rows)
    rec.send_columns(f"{root}/reward", indexes=times, columns=rr.Scalars.columns(scalars=rows.rewards))
    rec.send_columns(f"{root}/return", indexes=times,
                     columns=rr.Scalars.columns(scalars=rows.returns_so_far))
    has = ~np.isnan(rows.actions)
    if with_actions and has.any():
        rec.send_columns(f"{root}/action", indexes=_time_columns(rr, rows, has),
                         columns=rr.Scalars.columns(scalars=rows.actions[has]))


def length_groups(lengths: Sequence[float]) -> Dict[float, Tuple[str, str]]:
    """{pole length: (entity name, legend name)}; binned when there are many distinct lengths."""
    distinct = sorted({round(float(v), 3) for v in lengths if not math.isnan(v)})
    out: Dict[float, Tuple[str, str]] = {}
    if len(distinct) <= MAX_LENGTH_GROUPS:
        for v in lengths:
            r = round(float(v), 3)
            out[v] = (f"l_{r:.3f}", f"l = {r:.3f} m") if not math.isnan(v) else ("l_unknown", "l = ?")
        return out
    edges = np.linspace(distinct[0], distinct[-1], 9)  # 8 equal-width bins
    for v in lengths:
        if math.isnan(v):
            out[v] = ("l_unknown", "l = ?")
            continue
        b = min(int(np.searchsorted(edges, v, side="right")) - 1, 7)
        out[v] = (f"l_{edges[b]:.3f}_{edges[b + 1]:.3f}", f"l in [{edges[b]:.3f}, {edges[b + 1]:.3f}] m")
    return out


def _colour(fraction: float) -> Tuple[int, int, int]:
    """A viridis-like ramp (dark blue -> green -> yellow) without matplotlib."""
    stops = np.array([(68, 1, 84), (59, 82, 139), (33, 145, 140), (94, 201, 98), (253, 231, 37)], float)
    f = min(max(float(fraction), 0.0), 1.0) * (len(stops) - 1)
    i = min(int(f), len(stops) - 2)
    c = stops[i] + (stops[i + 1] - stops[i]) * (f - i)
    return tuple(int(round(v)) for v in c)


def log_returns(rec, rr, tracks: Sequence[EpisodeTrack]) -> List[str]:
    """One point per episode on the ``episode`` (and ``frame``) timeline, a series per length."""
    groups = length_groups([t.pole_length for t in tracks])
    lengths = [t.pole_length for t in tracks if not math.isnan(t.pole_length)]
    lo, hi = (min(lengths), max(lengths)) if lengths else (0.0, 1.0)
    entities: Dict[str, List[EpisodeTrack]] = {}
    for t in tracks:
        entity = f"/returns/{t.mode or 'unknown'}/{groups[t.pole_length][0]}"
        entities.setdefault(entity, []).append(t)
    for entity, members in sorted(entities.items()):
        mid = members[0].pole_length
        frac = 0.5 if hi <= lo or math.isnan(mid) else (mid - lo) / (hi - lo)
        mode = members[0].mode or "unknown"
        rec.log(entity, rr.SeriesPoints(colors=[_colour(frac)],
                                        names=[f"{mode}, {groups[mid][1]}"],
                                        markers=["circle" if mode == "eval" else "diamond"],
                                        marker_sizes=[3.0]), static=True)
        frames = np.array([t.frames[-1] if len(t.frames) else 0 for t in members], dtype=np.int64)
        rec.send_columns(entity, indexes=[
            rr.TimeColumn("episode", sequence=[t.episode for t in members]),
            rr.TimeColumn("frame", sequence=frames),
        ], columns=rr.Scalars.columns(scalars=[t.episode_return for t in members]))
    return sorted(entities)


def log_risk(rec, rr, rows: List[dict], alphas: Sequence[float], markdown: str) -> None:
    """Mean and CVaR against pole length: bar charts (any timeline), curves, and the table."""
    rec.log("/risk/table", rr.TextDocument(markdown, media_type=rr.MediaType.MARKDOWN), static=True)
    if not rows:
        return
    lengths = np.array([r["pole_length"] for r in rows])
    series = {"mean": np.array([r["mean"] for r in rows])}
    for i, a in enumerate(alphas):
        series[_risk_key(a)] = np.array([r["cvar"][i] for r in rows])
    gap = float(np.min(np.diff(lengths))) if len(lengths) > 1 else 0.1
    width = gap / (len(series) + 1)
    for j, (name, values) in enumerate(series.items()):
        colour = RISK_COLOURS.get(name, _colour(j / max(len(series) - 1, 1)))
        offset = (j - (len(series) - 1) / 2) * width
        rec.log(f"/risk/bars/{name}", rr.BarChart(values, abscissa=lengths + offset,
                                                  widths=np.full(len(lengths), width),
                                                  color=colour), static=True)
        label = "mean" if name == "mean" else name.replace("cvar_", "CVaR_")
        rec.log(f"/risk/curves/{name}", rr.SeriesLines(colors=[colour], names=[label]), static=True)
        rec.send_columns(f"/risk/curves/{name}", indexes=[
            rr.TimeColumn("pole_length_mm", sequence=np.round(lengths * 1000).astype(np.int64))],
            columns=rr.Scalars.columns(scalars=values))


def blueprint(rrb, env_ids: Sequence[int], kind: str, max_length: float, have: Dict[str, bool]):
    """The layout: drawings and step plots on the left, episodes and risk on the right."""
    if kind == "CartPole":
        (x0, x1), (y0, y1) = drawing.cartpole_extent(max_length)
    else:
        (x0, x1), (y0, y1) = drawing.acrobot_extent(max_length)
    left = []
    if have["system"]:
        left += [rrb.Spatial2DView(name=f"{kind} env {e}", origin=f"/system/env_{e}",
                                   visual_bounds=rrb.VisualBounds2D(x_range=[x0, x1], y_range=[y0, y1]))
                 for e in list(env_ids)[:MAX_SYSTEM_VIEWS]]
    if have["plots"]:
        left.append(rrb.Horizontal(
            rrb.TimeSeriesView(name="reward", origin="/plots", contents=["/plots/*/reward"]),
            rrb.TimeSeriesView(name="return so far", origin="/plots", contents=["/plots/*/return"]),
            *([rrb.TimeSeriesView(name="action", origin="/plots", contents=["/plots/*/action"])]
              if have["actions"] else []),
        ))
    right = [rrb.TimeSeriesView(name="return per episode, by pole length", origin="/returns")]
    if have["risk"]:
        right.append(rrb.Tabs(
            rrb.BarChartView(name="mean / CVaR vs pole length", origin="/risk/bars"),
            rrb.TimeSeriesView(name="risk curves (timeline pole_length_mm)", origin="/risk/curves"),
        ))
    right.append(rrb.Tabs(
        rrb.TextDocumentView(name="risk table", origin="/risk/table"),
        rrb.TextDocumentView(name="about this replay", origin="/info"),
    ))
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Vertical(*left) if left else rrb.TextDocumentView(origin="/info"),
                       rrb.Vertical(*right), column_shares=[3, 2]),
        rrb.TimePanel(timeline="frame", fps=RENDER_FPS.get(kind, 30)),
        collapse_panels=False,
    )


# ----------------------------------------------------------------------------- the command
def _ranges(values: Sequence[int]) -> str:
    """[0, 1, 2, 5, 7, 8] -> '0-2, 5, 7-8'."""
    out, vals = [], sorted(set(int(v) for v in values))
    i = 0
    while i < len(vals):
        j = i
        while j + 1 < len(vals) and vals[j + 1] == vals[j] + 1:
            j += 1
        out.append(str(vals[i]) if i == j else f"{vals[i]}-{vals[j]}")
        i = j + 1
    return ", ".join(out) or "none"


def read(path: Path, topics: Optional[Sequence[str]]):
    """read_bag with every failure as a one-line ReplayError."""
    from rsrl_eval_node.bag_reader import BagReadError, read_bag

    if not path.exists():
        raise ReplayError(f"no such file: {str(path)!r}")
    if path.is_dir():
        raise ReplayError(f"{str(path)!r} is a directory, not a bag file (bags/<run>.mcap)")
    try:
        contents = read_bag(path, topics=topics)
    except BagReadError as exc:
        raise ReplayError(str(exc)) from None
    except OSError as exc:
        raise ReplayError(f"cannot read {str(path)!r}: {exc.strerror or exc}") from None
    if topics:
        missing = [t for t in topics if t not in contents.topics]
        if missing:
            raise ReplayError(f"topic {', '.join(missing)} not in the bag (topics: "
                              f"{', '.join(sorted(contents.topics))})")
    return contents


def _output_path(args, bag: Path) -> Path:
    out = args.output if args.output is not None else bag.with_suffix(".rrd")
    if out.suffix != ".rrd":
        raise ReplayError(f"the output must be an .rrd file (a Rerun recording), got {str(out)!r}")
    if out.exists() and out.resolve() == bag.resolve():
        raise ReplayError(f"refusing to overwrite the bag {str(bag)!r}")
    if out.is_dir():
        raise ReplayError(f"{str(out)!r} is a directory")
    if not out.parent.is_dir():
        raise ReplayError(f"the output directory {str(out.parent)!r} does not exist")
    return out


def _run(args: argparse.Namespace) -> int:
    bag: Path = args.bag
    out = _output_path(args, bag)
    contents = read(bag, args.topics)
    records = select_episodes(contents, args.episode, args.env_id, args.mode)
    tracks = [episode_track(r) for r in records]
    drawn = [t for t in tracks if len(t.steps)]
    kinds = sorted({t.kind for t in drawn if t.kind})
    if len(kinds) > 1:
        raise ReplayError(f"the selection mixes environments {kinds}; pick one with --env-id")
    kind = kinds[0] if kinds else ""
    if drawn and not kind:
        raise ReplayError("cannot tell the environment (EnvStep.header.frame_id is neither "
                          "CartPole nor Acrobot and the observation size is unknown)")
    n_frames = assign_frames(drawn)
    env_ids = sorted({t.env_id for t in drawn})
    have_actions = any((~np.isnan(t.actions)).any() for t in drawn)
    rows, alphas = risk_rows(contents, records)
    recorded_report = contents.risk_reports[-1] if contents.risk_reports else None

    print(f"rsrl replay: {bag}: {kind or 'unknown environment'}, {len(contents.episodes)} episodes "
          f"in the bag, {len(contents.risk_reports)} risk report(s)"
          + (f"; replaying {len(tracks)} selected" if len(tracks) != len(contents.episodes) else ""))
    notes = _notes(contents, bag, tracks, drawn, args)
    for line in notes:
        print(line)

    import rerun as rr
    import rerun.blueprint as rrb

    max_length = max([t.pole_length for t in drawn if not math.isnan(t.pole_length)],
                     default=drawing.ACROBOT_LINK_LENGTH_2 if kind == "Acrobot" else 0.5)
    have = {"system": bool(drawn), "plots": bool(drawn), "actions": have_actions,
            "risk": bool(rows)}
    layout = blueprint(rrb, env_ids, kind or "CartPole", max_length, have)
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=f"{bag.stem}")
    rec.save(str(out), default_blueprint=layout)
    for e in env_ids:
        log_static_scene(rec, rr, e, kind)
    for e in env_ids:
        env_rows = step_rows([t for t in drawn if t.env_id == e])
        log_system(rec, rr, env_rows)
        log_plots(rec, rr, env_rows, have_actions)
    return_entities = log_returns(rec, rr, [t for t in tracks if t.finished or t.mode])
    log_risk(rec, rr, rows, alphas, risk_markdown(rows, alphas, recorded_report))
    rec.log("/info", rr.TextDocument(_info_markdown(bag, contents, tracks, drawn, n_frames, notes),
                                     media_type=rr.MediaType.MARKDOWN), static=True)
    rec.flush()
    rec.disconnect()  # finishes the .rrd (footer) before anyone opens it

    steps = sum(len(t.steps) for t in drawn)
    print(f"replayed {len(tracks)} episode(s), {steps} steps in {n_frames} frames"
          f"{'' if have_actions or not drawn else ' (no actions recorded)'}; "
          f"{len(return_entities)} return series; risk table: "
          + (f"{len(rows)} pole length(s)" if rows else "no eval episodes"))
    print(f"wrote {out} ({out.stat().st_size / 1024:.0f} KiB); open it with: rerun {out}")
    if args.spawn or args.web:
        return _view(out, args)
    return 0


def _notes(contents, bag: Path, tracks, drawn, args) -> List[str]:
    notes = []
    ending = contents.unfinished_episodes()  # key -> "abandoned" (reset) or "cut off"
    if contents.truncated:
        partial = [t for t in tracks if not t.finished and ending.get(t.key) == "cut off"]
        abandoned = [t for t in tracks if not t.finished and ending.get(t.key) == "abandoned"]
        notes.append(
            f"warning: {contents.truncation_error} Replaying it as far as it goes: "
            f"{len(tracks) - len(partial) - len(abandoned)} complete episode(s)"
            + (f", {len(partial)} cut off ({', '.join(f'env {t.env_id} episode {t.episode}: {len(t.steps)} steps' for t in partial)})"
               if partial else "")
            + (f", {len(abandoned)} abandoned before their end (a reset or restart began the next one)"
               if abandoned else "") + ".")
        if args.recover:
            from rsrl_eval_node.bag_reader import recover_bag
            try:
                dst, copied = recover_bag(bag)
                notes.append(f"wrote {dst} ({copied} messages), a finished copy Rerun can open: "
                             f"rerun {dst}")
            except FileExistsError as exc:
                notes.append(f"note: {exc}; the recovered copy is already there")
        else:
            notes.append("note: Rerun cannot open this bag itself (no MCAP summary); use --recover "
                         f"for a finished copy, or `rerun mcap convert --recover {bag} -o x.rrd`.")
    unfinished = [t for t in tracks if not t.finished and not contents.truncated]
    stopped = [t for t in unfinished if ending.get(t.key) == "cut off"]
    if stopped:
        notes.append(f"note: {len(stopped)} episode(s) have no last step in the bag "
                     "(recording stopped mid-episode); drawn as far as recorded.")
    if len(unfinished) > len(stopped):
        notes.append(f"note: {len(unfinished) - len(stopped)} episode(s) were abandoned before "
                     "their end (a reset or restart began the next one); drawn as far as played.")
    if tracks and not drawn:
        notes.append("note: no EnvStep messages in the selection: only the returns and risk are shown.")
    for p in contents.problems[:5]:
        notes.append(f"note: {p}")
    return notes


def _info_markdown(bag, contents, tracks, drawn, n_frames, notes) -> str:
    lines = [f"# Replay of `{bag.name}`", "",
             f"* {len(tracks)} episode(s) replayed of {len(contents.episodes)} in the bag, "
             f"{sum(len(t.steps) for t in drawn)} steps, {n_frames} frames",
             f"* topics: {', '.join(f'`{t}` ({contents.message_counts.get(t, 0)})' for t in sorted(contents.topics))}",
             "* timelines: `frame` (play this), `step` (within an episode: select one episode), "
             "`episode` (returns), `pole_length_mm` (risk curves), `bag_time`",
             "* CartPole's pole is drawn 2 x the recorded half length `length`; Acrobot's link 1 is "
             "the recorded LINK_LENGTH_1, link 2 is 1 m"]
    if notes:
        lines += ["", "## Notes", ""] + [f"* {n}" for n in notes]
    return "\n".join(lines) + "\n"


def _rerun_binary() -> str:
    """The viewer binary of the installed rerun-sdk.

    Not the `rerun` entry point: that is a Python wrapper (rerun_cli/__main__.py) which drops the
    viewer's exit code (`python -m rerun_cli` exits 0 when the viewer fails) and, when signalled,
    leaves the real binary running.
    """
    if os.environ.get("RERUN_CLI_PATH"):
        return os.environ["RERUN_CLI_PATH"]
    try:
        import rerun_cli
    except ImportError:
        raise ReplayError("rerun-sdk's viewer (package rerun_cli) is not installed; "
                          "open the .rrd with another Rerun viewer") from None
    exe = Path(rerun_cli.__file__).parent / ("rerun.exe" if sys.platform.startswith("win") else "rerun")
    if not exe.exists():
        raise ReplayError(f"the Rerun viewer binary is missing ({exe})")
    return str(exe)


def _view(out: Path, args) -> int:
    """Open the recording in a viewer that listens on 127.0.0.1 only; wait for it (Ctrl-C ends it).

    The rerun CLI binds 0.0.0.0 unless told otherwise, for the native viewer's own server too,
    so --bind 127.0.0.1 is always passed. The viewer is started in a session of its own and
    stopped through its process group.
    """
    cmd = [_rerun_binary(), "--bind", "127.0.0.1", "--port", str(args.grpc_port)]
    if args.web:
        cmd += ["--web-viewer", "--web-viewer-port", str(args.web_port)]
        print(f"serving the web viewer on http://127.0.0.1:{args.web_port}/?url=rerun%2Bhttp%3A%2F%2F"
              f"127.0.0.1%3A{args.grpc_port}%2Fproxy (localhost only; Ctrl-C stops it)")
    else:
        print("opening the native viewer")
    cmd.append(str(out))

    def stop(signum, frame):  # SIGTERM ends the viewer like Ctrl-C does
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, stop)
    proc = subprocess.Popen(cmd, start_new_session=True)
    try:
        code = proc.wait()
        if code != 0:
            print(f"rsrl replay: the viewer exited with code {code} (no display? use --web, or "
                  f"open {out} elsewhere)", file=sys.stderr)
        return code
    except KeyboardInterrupt:
        try:
            os.killpg(proc.pid, signal.SIGINT)
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        except ProcessLookupError:
            pass
        print("viewer stopped")
        return 0
    finally:
        signal.signal(signal.SIGTERM, previous)
