"""`rsrl replay BAG`: turn an rsrl MCAP bag into a Rerun recording with a ready layout.

::

    rsrl replay bags/rsrl_20250101-120000_000000.mcap              # writes ...000000.rrd beside it
    rsrl replay BAG -o run.rrd                                       # headless: just the file
    rsrl replay BAG --spawn                                          # + the native viewer
    rsrl replay BAG --web                                            # + the web viewer, localhost only
    rsrl replay BAG --episode 3 7 --env-id 0 --mode eval --topics /env/step /agent/episode

What the recording holds (entity paths; the blueprint lays them out, every view naming its
entities explicitly: Rerun's queries support only a trailing ``/**`` wildcard):

* ``/system/env_<i>/...``: the system as gymnasium draws it, in metres (rsrl_bringup.drawing),
  y flipped for Rerun's 2D view (y down): CartPole ``track``, ``cart`` (a bar), ``pole`` (2 x
  the recorded half length, from the axle), ``axle``; Acrobot ``goal`` line (above the joint),
  ``links`` (link 1 = the recorded LINK_LENGTH_1, link 2 = 1 m), ``joints``; ``caption`` below
  the track. One row per recorded step.
* ``/plots/env_<i>/pole_angle`` (CartPole, degrees) or ``tip_height`` (Acrobot), ``return``
  (return so far in the episode), ``action`` (no aggregation), ``reward`` (only if it varies).
* ``/returns/<mode>/<pole length>``: the learning curve, one point per episode of the whole
  run, one series per (mode, pole length), on the ``episode``, ``bag_time`` and ``frame``
  timelines.
* ``/risk/table``: the evaluator's last recorded RiskReport (markdown), checked against the
  episodes its rows name (RiskRow.counted_*), with the worst counted episode per length;
  ``/risk/chart`` (mean and CVaR vs pole length) and ``/risk/distribution`` (the return
  histogram per pole length side by side, the CVaR_alpha tail marked): static images
  (rsrl_bringup.replay_charts), so they show on every timeline.
* ``/info``: what was replayed, and what was missing or cut off.

Timelines: ``frame`` (the replayed EnvStep messages in recorded order: play this one),
``step`` (step within the episode: use it with one episode selected), ``episode`` and
``bag_time`` (recording time; the default with ``--episode``, which reads only the summaries
and the chosen episodes' time window through the MCAP index).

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
RISK_TABS = ("table", "chart", "distribution", "metrics")

# gymnasium's colours, except the cart and track: gymnasium's black disappears on Rerun's dark
# theme, so they are mid-greys that read on both themes
CART_COLOUR = (120, 130, 150)
TRACK_COLOUR = (150, 150, 150)
CAPTION_COLOUR = (150, 150, 150)
POLE_COLOUR = (202, 152, 101)
AXLE_COLOUR = (129, 132, 203)
LINK_COLOUR = (0, 204, 204)
JOINT_COLOUR = (204, 204, 0)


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
                        help="read only these bag topics (e.g. /env/step /agent/episode); "
                             "the parts of the layout that need the others are left out")
    parser.add_argument("--risk-tab", choices=RISK_TABS, default="table",
                        help="which tab of the risk panel is open at the start: the evaluator's "
                             "table (default), the mean/CVaR chart, the return distribution or the "
                             "agent's training metrics (replay_metrics)")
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
    end_time_ns: int = 0  # log time of the last recorded step (else the summary's stamp)
    frames: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    run_id: int = 0  # the env node's run (rsrl_common.run_id); episode counters restart per run

    @property
    def key(self) -> Tuple[int, int, int]:
        return self.run_id, self.env_id, self.episode


def episode_track(ep) -> EpisodeTrack:
    """An EpisodeTrack from a bag_reader RecordedEpisode.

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
    stamp = summary.get("header", {}).get("stamp", {})
    end = int(times[-1]) if len(times) else int(stamp.get("sec", 0)) * 10**9 + int(stamp.get("nanosec", 0))
    return EpisodeTrack(
        env_id=ep.env_id, episode=ep.episode, kind=kind, pole_length=float(length),
        mode=str(summary.get("mode", "")), steps=steps, observations=obs, rewards=rewards,
        log_times_ns=times, actions=actions, finished=ep.finished or bool(summary) and not len(steps),
        episode_return=ret, end_time_ns=end, run_id=ep.run_id)


def select_episodes(contents, episodes: Optional[Sequence[int]], env_ids: Optional[Sequence[int]],
                    mode: Optional[str]) -> List:
    """The RecordedEpisodes chosen by the flags, in bag order; ReplayError names what is missing."""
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


def _length_key(value: float) -> float:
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
        out.setdefault(_length_key(length), []).append((ep.run_id, ep.env_id, ep.episode))
    return out


def _episode_return(contents, key) -> Optional[float]:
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
            k = _length_key(r["pole_length"])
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
            rets = [_episode_return(contents, key) for key in counted[_length_key(r["pole_length"])]]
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
    rows = [risk_summary([_episode_return(contents, k) for k in keys], alphas).as_risk_row(length)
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
        scored = [(ret, key) for key in keys if (ret := _episode_return(contents, key)) is not None]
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
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in table.rows:
        w = worst.get(_length_key(r["pole_length"]))
        frame = first_frames.get(w[0]) if w else None
        lines.append("| " + " | ".join(
            [f"{r['pole_length']:.3f}", str(r["num_episodes"]), f"{r['mean']:.2f}", f"{r['std']:.2f}"]
            + [f"{v:.2f}" for v in r["cvar"]]
            + ([] if live else
               [f"{w[0][2]} ({w[1]:.0f})" + (f" env {w[0][1]}" if w and w[0][1] else "") if w else "-",
                str(frame) if frame is not None else "-"])) + " |")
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
    """The parts of the drawing that never move, and the styles of the moving ones.

    Everything goes through drawing.to_view (Rerun's 2D y axis points down). The colours are
    mid-tones that read on the dark and the light theme alike; draw_order stacks track < cart <
    pole < axle.
    """
    root = f"/system/env_{env_id}"
    if kind == "CartPole":
        w = drawing.TRACK_HALF_WIDTH
        rec.log(f"{root}/track", rr.LineStrips2D([drawing.to_view([[-w, 0.0], [w, 0.0]])],
                                                 colors=[TRACK_COLOUR], radii=0.01, draw_order=1.0),
                static=True)
        # The cart as a bar of its height (Boxes2D draws outlines only): a strip between the
        # centres of its rounded ends.
        rec.log(f"{root}/cart", rr.LineStrips2D.from_fields(
            radii=[drawing.CART_HEIGHT / 2], colors=[CART_COLOUR], draw_order=2.0), static=True)
        rec.log(f"{root}/pole", rr.LineStrips2D.from_fields(
            radii=[drawing.POLE_WIDTH / 2], colors=[POLE_COLOUR], draw_order=3.0), static=True)
        rec.log(f"{root}/axle", rr.Points2D.from_fields(
            radii=[drawing.POLE_WIDTH / 2], colors=[AXLE_COLOUR], draw_order=4.0), static=True)
    elif kind == "Acrobot":
        w = drawing.ACROBOT_GOAL_HALF_WIDTH
        h = drawing.ACROBOT_GOAL_HEIGHT
        rec.log(f"{root}/goal", rr.LineStrips2D([drawing.to_view([[-w, h], [w, h]])],
                                                colors=[TRACK_COLOUR], radii=0.01, draw_order=1.0),
                static=True)
        rec.log(f"{root}/links", rr.LineStrips2D.from_fields(
            radii=[drawing.ACROBOT_LINK_WIDTH / 2], colors=[LINK_COLOUR], draw_order=2.0), static=True)
        rec.log(f"{root}/joints", rr.Points2D.from_fields(
            radii=[drawing.ACROBOT_JOINT_RADIUS], colors=[JOINT_COLOUR], draw_order=3.0), static=True)
    rec.log(f"{root}/caption", rr.Points2D.from_fields(
        radii=[0.001], colors=[CAPTION_COLOUR], show_labels=True), static=True)


def caption_position(kind: str) -> np.ndarray:
    """Where the caption goes, in view coordinates: below everything that moves."""
    if kind == "CartPole":
        return drawing.to_view([0.0, -drawing.CAPTION_DEPTH])
    (x0, _), (y0, _) = drawing.acrobot_extent(1.0)
    return drawing.to_view([0.0, y0 + 0.15])  # under the lowest reach of the links


def log_system(rec, rr, rows: StepRows) -> None:
    """One drawing per recorded step (view coordinates, see drawing.to_view)."""
    root = f"/system/env_{rows.env_id}"
    times = _time_columns(rr, rows)
    if rows.kind == "CartPole":
        x, theta = drawing.cartpole_state(rows.observations)
        centre, pivot, tip = drawing.cartpole_points(x, theta, rows.pole_lengths)
        half = drawing.CART_WIDTH / 2 - drawing.CART_HEIGHT / 2
        ends = np.stack([centre - [half, 0.0], centre + [half, 0.0]], axis=1)
        rec.send_columns(f"{root}/cart", indexes=times,
                         columns=rr.LineStrips2D.columns(strips=drawing.to_view(ends)))
        rec.send_columns(f"{root}/pole", indexes=times, columns=rr.LineStrips2D.columns(
            strips=drawing.to_view(np.stack([pivot, tip], axis=1))))
        rec.send_columns(f"{root}/axle", indexes=times,
                         columns=rr.Points2D.columns(positions=drawing.to_view(pivot)))
    elif rows.kind == "Acrobot":
        t1, t2 = drawing.acrobot_angles(rows.observations)
        base, elbow, tip = drawing.acrobot_points(t1, t2, rows.pole_lengths)
        rec.send_columns(f"{root}/links", indexes=times, columns=rr.LineStrips2D.columns(
            strips=drawing.to_view(np.stack([base, elbow, tip], axis=1))))
        rec.send_columns(f"{root}/joints", indexes=times, columns=rr.Points2D.columns(
            positions=drawing.to_view(np.stack([base, elbow], axis=1).reshape(-1, 2))).partition(
                [2] * len(base)))
    spot = np.tile(caption_position(rows.kind), (len(rows.steps), 1))
    rec.send_columns(f"{root}/caption", indexes=times,
                     columns=rr.Points2D.columns(positions=spot, labels=rows.captions))


def state_signal(rows: StepRows) -> Tuple[str, str, np.ndarray]:
    """(entity leaf, view name, values): the one state variable that tells how an episode goes:
    CartPole's pole angle (the episode ends at +-12 degrees), Acrobot's tip height (goal 1 m)."""
    if rows.kind == "CartPole":
        return "pole_angle", "pole angle [deg] (falls at +-12)", np.degrees(rows.observations[:, 2])
    t1, t2 = drawing.acrobot_angles(rows.observations)
    _, _, tip = drawing.acrobot_points(t1, t2, rows.pole_lengths)
    return "tip_height", "tip height [m] (goal 1 m)", tip[:, 1]


def rewards_vary(rows: StepRows) -> bool:
    """False when every reward after a reset is the same (CartPole's 1, Acrobot's -1): a flat
    reward plot says nothing the return plot does not."""
    r = rows.rewards[rows.steps > 0]
    return bool(len(r)) and bool(np.ptp(r) > 0)


def log_plots(rec, rr, rows: StepRows, with_actions: bool, with_reward: bool) -> None:
    """State, return so far, action (if recorded) and reward (if it varies) against the step."""
    root = f"/plots/env_{rows.env_id}"
    times = _time_columns(rr, rows)
    leaf, _, values = state_signal(rows)
    rec.send_columns(f"{root}/{leaf}", indexes=times, columns=rr.Scalars.columns(scalars=values))
    rec.log(f"{root}/{leaf}", rr.SeriesLines(names=[f"env {rows.env_id}"]), static=True)
    rec.send_columns(f"{root}/return", indexes=times,
                     columns=rr.Scalars.columns(scalars=rows.returns_so_far))
    rec.log(f"{root}/return", rr.SeriesLines(names=[f"env {rows.env_id}"]), static=True)
    if with_reward:
        rec.send_columns(f"{root}/reward", indexes=times, columns=rr.Scalars.columns(scalars=rows.rewards))
    has = ~np.isnan(rows.actions)
    if with_actions and has.any():
        # Off: zoomed out, Rerun would average 0/1 pushes into a flat 0.5
        rec.log(f"{root}/action", rr.SeriesLines(
            names=[f"env {rows.env_id}"], aggregation_policy="Off", interpolation_mode="StepAfter"),
            static=True)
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


TRAIN_COLOUR = (170, 170, 170)


def _colour(fraction: float) -> Tuple[int, int, int]:
    """A ramp blue -> teal -> green -> amber -> coral (pole length), without matplotlib: no
    stop is so dark that it vanishes on the dark theme or so pale that it does on the light one."""
    stops = np.array([(66, 146, 255), (0, 190, 170), (120, 200, 60), (240, 180, 30), (240, 90, 70)], float)
    f = min(max(float(fraction), 0.0), 1.0) * (len(stops) - 1)
    i = min(int(f), len(stops) - 2)
    c = stops[i] + (stops[i + 1] - stops[i]) * (f - i)
    return tuple(int(round(v)) for v in c)


def log_returns(rec, rr, tracks: Sequence[EpisodeTrack], with_frames: bool) -> List[str]:
    """The learning curve: one point per episode, a series per (mode, pole length), on the
    ``episode`` and ``bag_time`` timelines and, in a full replay, ``frame`` (its last step)."""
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
        rec.log(entity, rr.SeriesPoints(colors=[_colour(frac) if mode == "eval" else TRAIN_COLOUR],
                                        names=[f"{mode} {groups[mid][1]}"],
                                        markers=["circle" if mode == "eval" else "diamond"],
                                        marker_sizes=[2.5]), static=True)
        indexes = [rr.TimeColumn("episode", sequence=[t.episode for t in members]),
                   rr.TimeColumn("bag_time", timestamp=np.array(
                       [t.end_time_ns for t in members], dtype=np.int64).astype("datetime64[ns]"))]
        if with_frames:
            indexes.append(rr.TimeColumn("frame", sequence=np.array(
                [t.frames[-1] if len(t.frames) else 0 for t in members], dtype=np.int64)))
        rec.send_columns(entity, indexes=indexes,
                         columns=rr.Scalars.columns(scalars=[t.episode_return for t in members]))
    return sorted(entities)


def log_risk(rec, rr, contents, table: RiskTable, markdown: str, trained_at: float,
             charts: bool = True) -> List[str]:
    """The risk table (markdown) and, with rows, the two charts (static images)."""
    rec.log("/risk/table", rr.TextDocument(markdown, media_type=rr.MediaType.MARKDOWN), static=True)
    if not table.rows or not charts:
        return ["/risk/table"]
    from . import replay_charts

    what = ("evaluator's RiskReport" if table.source == "report" else "recomputed from the bag")
    title = f"{table.algorithm or '?'}, beta {table.beta:g} ({what})"
    rec.log("/risk/chart", rr.EncodedImage(contents=replay_charts.risk_chart_png(
        table.rows, table.alphas, title, trained_at), media_type="image/png"), static=True)
    alpha = min(table.alphas)
    i = list(table.alphas).index(alpha)
    returns = {}
    for r in table.rows:
        vals = [v for k in table.counted.get(_length_key(r["pole_length"]), [])
                if (v := _episode_return(contents, k)) is not None]
        if vals:
            returns[r["pole_length"]] = vals
    if not returns:
        return ["/risk/table", "/risk/chart"]
    rec.log("/risk/distribution", rr.EncodedImage(contents=replay_charts.distribution_png(
        returns, alpha, {r["pole_length"]: r["cvar"][i] for r in table.rows},
        {r["pole_length"]: r["value_at_risk"][i] for r in table.rows},
        f"return per pole length, the episodes each row counts ({title})"),
        media_type="image/png"), static=True)
    return ["/risk/table", "/risk/chart", "/risk/distribution"]


def curve_name(tracks: Sequence[EpisodeTrack]) -> str:
    """The learning curve's title, which says what the colours mean (a legend would cover it)."""
    lengths = sorted({round(t.pole_length, 3) for t in tracks if t.mode == "eval"
                      and not math.isnan(t.pole_length)})
    colours = (f"eval ● by pole length, blue {lengths[0]:g} m → red {lengths[-1]:g} m"
               if len(lengths) > 1 else "eval ●")
    return f"return per episode, whole run: train ◆ grey, {colours}"


def _whole_run(rrb, timelines: Sequence[str]):
    return [rrb.VisibleTimeRange(t, start=rrb.TimeRangeBoundary.infinite(),
                                 end=rrb.TimeRangeBoundary.infinite()) for t in timelines]


def blueprint(rrb, env_ids: Sequence[int], kind: str, max_length: float, have: Dict[str, object],
              timeline: str = "frame"):
    """The layout: drawings and step plots on the left, learning curve and risk on the right.

    Every view names the entities it shows explicitly (Rerun's queries support only a trailing
    ``/**`` wildcard; ``/plots/*/reward`` would match nothing).
    """
    if kind == "CartPole":
        (x0, x1), y = drawing.cartpole_extent(max_length)
    else:
        (x0, x1), y = drawing.acrobot_extent(max_length)
    shown = list(env_ids)[:MAX_SYSTEM_VIEWS]
    left = []
    if have["system"]:
        left += [rrb.Spatial2DView(name=f"{kind} env {e}", origin=f"/system/env_{e}",
                                   visual_bounds=rrb.VisualBounds2D(x_range=[x0, x1],
                                                                    y_range=list(drawing.view_range(y))))
                 for e in shown]
    # the step plots show the last few episodes up to the cursor
    recent = [rrb.VisibleTimeRange("frame", start=rrb.TimeRangeBoundary.cursor_relative(seq=-600),
                                   end=rrb.TimeRangeBoundary.cursor_relative(seq=60))]
    if have["plots"]:
        leaf, state_name = have["state"]
        plots = [rrb.TimeSeriesView(name=state_name, origin="/plots",
                                    contents=[f"/plots/env_{e}/{leaf}" for e in env_ids],
                                    time_ranges=recent, plot_legend=rrb.PlotLegend(visible=len(env_ids) > 1)),
                 rrb.TimeSeriesView(name="return so far", origin="/plots",
                                    contents=[f"/plots/env_{e}/return" for e in env_ids],
                                    time_ranges=recent, plot_legend=rrb.PlotLegend(visible=len(env_ids) > 1))]
        if have["actions"]:
            top = 2.1 if kind == "Acrobot" else 1.1
            plots.append(rrb.TimeSeriesView(
                name="action (CartPole 0 left, 1 right)" if kind == "CartPole" else "action (0 -1, 1 0, 2 +1)",
                origin="/plots", contents=[f"/plots/env_{e}/action" for e in env_ids],
                time_ranges=recent, axis_y=rrb.ScalarAxis(range=(-0.1, top)),
                plot_legend=rrb.PlotLegend(visible=len(env_ids) > 1)))
        if have["reward"]:
            plots.append(rrb.TimeSeriesView(name="reward", origin="/plots",
                                            contents=[f"/plots/env_{e}/reward" for e in env_ids],
                                            time_ranges=recent))
        left.append(rrb.Horizontal(*plots))
    right = [rrb.TimeSeriesView(name=have.get("curve_name", "return per episode"), origin="/returns",
                                contents=list(have["returns"]),
                                time_ranges=_whole_run(rrb, ("frame", "episode", "bag_time", "step")),
                                axis_x=rrb.TimeAxis(view_range=rrb.TimeRange(
                                    start=rrb.TimeRangeBoundary.infinite(),
                                    end=rrb.TimeRangeBoundary.infinite())),
                                plot_legend=rrb.PlotLegend(visible=False))] if have["returns"] else []
    tabs = [rrb.TextDocumentView(name="risk table (evaluator)", origin="/risk/table")]
    if "/risk/chart" in have["risk"]:
        tabs.append(rrb.Spatial2DView(name="mean / CVaR vs pole length", origin="/risk/chart"))
    if "/risk/distribution" in have["risk"]:
        tabs.append(rrb.Spatial2DView(name="return distribution per pole length",
                                      origin="/risk/distribution"))
    tabs += [have["metrics"]] if have.get("metrics") is not None else []   # replay_metrics.view()
    tabs.append(rrb.TextDocumentView(name="about this replay", origin="/info"))
    wanted = {"table": "/risk/table", "chart": "/risk/chart", "distribution": "/risk/distribution",
              "metrics": "/metrics"}[have.get("risk_tab", "table")]
    active = next((i for i, v in enumerate(tabs) if str(getattr(v, "origin", "/metrics")) == wanted), 0)
    right.append(rrb.Tabs(*tabs, active_tab=active))
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Vertical(*left, row_shares=[2] * len(left[:-1]) + [1]) if left
                       else rrb.TextDocumentView(origin="/info"),
                       rrb.Vertical(*right, row_shares=[1, 1.2][:len(right)]), column_shares=[1, 1]),
        rrb.TimePanel(timeline=timeline, fps=RENDER_FPS.get(kind, 30), play_state="paused",
                      state="expanded"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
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


def read_episodes_indexed(path: Path, episodes: Sequence[int], env_ids: Optional[Sequence[int]]):
    """Read only what ``--episode`` needs through the MCAP summary's chunk index: every
    EpisodeSummary and RiskReport (small; they give the learning curve and the risk table), and
    the EnvStep/Action messages of the time window around the chosen episodes.

    The window of episode N of an env runs from the log time of the summary of its episode
    N - 2 (episode N - 1 lies between, so N's first step cannot come earlier) to that of episode
    N + 1 (an action for N's last step can be recorded after N's summary). Returns None, and
    the caller reads the whole bag, when the file has no summary (cut off) or a chosen episode
    does not come out complete (first step 0, the summary's length + 1 steps).
    """
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from rsrl_eval_node import bag_reader
    from rsrl_eval_node import ros2_schemas as schemas
    from rsrl_eval_node.bag_writer import to_plain

    contents = bag_reader.BagContents(path=str(path), file_size=path.stat().st_size)
    try:
        with open(path, "rb") as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                return None
            header = reader.get_header()
            contents.profile, contents.library = header.profile, header.library
            by_schema: Dict[str, List[str]] = {}
            for cid, channel in summary.channels.items():
                schema = summary.schemas.get(channel.schema_id)
                contents.topics[channel.topic] = schema.name if schema else ""
                contents.channel_metadata[channel.topic] = dict(channel.metadata)
                contents.message_counts[channel.topic] = int(
                    summary.statistics.channel_message_counts.get(cid, 0))
                by_schema.setdefault(contents.topics[channel.topic], []).append(channel.topic)
            if not any(t.startswith(schemas.RSRL_PACKAGE + "/") for t in contents.topics.values()):
                return None  # let the full reader say what is wrong with it
            factory = DecoderFactory()
            decoders: Dict[int, object] = {}

            def decode(schema, channel, message):
                if channel.id not in decoders:
                    decoders[channel.id] = factory.decoder_for(channel.message_encoding, schema)
                return to_plain(decoders[channel.id](message.data))

            summary_times: Dict[Tuple[int, int, int], int] = {}   # (run_id, env_id, episode) ->
            small = by_schema.get(schemas.EPISODE_SUMMARY, []) + by_schema.get(schemas.RISK_REPORT, [])
            for schema, channel, message in reader.iter_messages(topics=small, log_time_order=True):
                msg = decode(schema, channel, message)
                if schema.name == schemas.EPISODE_SUMMARY:
                    bag_reader._add_summary(contents, msg)
                    summary_times[(int(msg.get("run_id", 0)), int(msg["env_id"]), int(msg["episode"]))] = message.log_time
                else:
                    contents.risk_reports.append(msg)
            wanted = {k for k in summary_times if k[2] in set(episodes)
                      and (not env_ids or k[1] in set(env_ids))}
            if not wanted:
                return None  # the full read names what is missing
            first, last = summary.statistics.message_start_time, summary.statistics.message_end_time
            start = min(summary_times.get((r, e, k - 2), first) for r, e, k in wanted)
            end = max(summary_times.get((r, e, k + 1), last) for r, e, k in wanted)
            big = by_schema.get(schemas.ENV_STEP, []) + by_schema.get(schemas.ACTION, [])
            for schema, channel, message in reader.iter_messages(
                    topics=big, starting_at=start, ending_at=end, log_time_order=True):
                msg = decode(schema, channel, message)
                run = int(msg.get("run_id", 0))
                keep = [i for i, key in enumerate(zip(msg["env_id"], msg["episode"]))
                        if (run, int(key[0]), int(key[1])) in wanted]
                if not keep:
                    continue
                if schema.name == schemas.ENV_STEP:
                    d = int(msg["observation_size"])
                    msg["observation"] = [v for i in keep for v in msg["observation"][i * d:(i + 1) * d]]
                    for name in ("env_id", "episode", "step", "reward", "terminated", "truncated",
                                 "pole_length"):
                        msg[name] = [msg[name][i] for i in keep]
                    bag_reader._add_env_step(contents, msg, message.log_time)
                else:
                    for name in ("env_id", "episode", "step", "action"):
                        msg[name] = [msg[name][i] for i in keep]
                    bag_reader._add_action(contents, msg)
    except (McapError, OSError, ValueError, KeyError):
        return None
    for key in wanted:
        ep = contents.episodes[key]
        if not ep.steps or min(ep.steps) != 0 or len(set(ep.steps)) != int(ep.summary["length"]) + 1:
            return None
    return contents


def _run(args: argparse.Namespace) -> int:
    bag: Path = args.bag
    out = _output_path(args, bag)
    contents = None
    if args.episode and not args.topics and bag.is_file():
        contents = read_episodes_indexed(bag, args.episode, args.env_id)
    indexed = contents is not None
    if contents is None:
        contents = read(bag, args.topics)
    records = select_episodes(contents, args.episode, args.env_id, args.mode)
    if indexed:  # the other episodes were read as summaries only: not drawn
        records = [r for r in records if r.steps]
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
    table = risk_table(contents)
    # the learning curve covers the whole run, whatever is drawn
    drawn_by_key = {t.key: t for t in drawn}
    curve = [drawn_by_key.get(k) or episode_track(r) for k, r in contents.episodes.items()]
    curve = [t for t in curve if t.finished or t.mode]
    if not indexed and drawn:
        all_times = np.unique(np.concatenate([t.log_times_ns for t in drawn]))
        for t in curve:
            if t.key not in drawn_by_key:
                t.frames = np.array([max(int(np.searchsorted(all_times, t.end_time_ns, "right")) - 1, 0)])
    first_frames = {t.key: int(t.frames[0]) for t in drawn if len(t.frames)}
    worst = worst_episodes(contents, table)
    train_lengths = {round(t.pole_length, 6) for t in curve if t.mode == "train"}
    trained_at = train_lengths.pop() if len(train_lengths) == 1 else math.nan

    print(f"rsrl replay: {bag}: {kind or 'unknown environment'}, {len(contents.episodes)} episodes "
          f"in the bag, {len(contents.risk_reports)} risk report(s)"
          + (f"; replaying {len(tracks)} selected" if len(tracks) != len(contents.episodes) else "")
          + ("; read through the MCAP index (summaries + the chosen episodes' time window)"
             if indexed else ""))
    notes = _notes(contents, bag, tracks, drawn, args)
    for line in notes:
        print(line)

    import rerun as rr
    import rerun.blueprint as rrb

    max_length = max([t.pole_length for t in drawn if not math.isnan(t.pole_length)],
                     default=drawing.ACROBOT_LINK_LENGTH_2 if kind == "Acrobot" else 0.5)
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=f"{bag.stem}")
    rec.save(str(out))
    rec.send_recording_name(f"rsrl replay {bag.name}")
    with_reward = False
    state = ("pole_angle", "pole angle [deg]")
    for e in env_ids:
        log_static_scene(rec, rr, e, kind)
    for e in env_ids:
        env_rows = step_rows([t for t in drawn if t.env_id == e])
        with_reward = with_reward or rewards_vary(env_rows)
    for e in env_ids:
        env_rows = step_rows([t for t in drawn if t.env_id == e])
        log_system(rec, rr, env_rows)
        log_plots(rec, rr, env_rows, have_actions, with_reward)
        state = state_signal(env_rows)[:2]
    return_entities = log_returns(rec, rr, curve, with_frames=not indexed)
    # the charts take matplotlib (~2 s); --episode is for looking at one episode quickly
    risk_entities = log_risk(rec, rr, contents, table, risk_markdown(table, worst, first_frames),
                             trained_at, charts=not args.episode)
    from . import replay_metrics
    metrics_tab, metrics_note = replay_metrics.replay(rec, rr, rrb, bag, table.algorithm, None if indexed or not drawn
                                                      else np.unique(np.concatenate([t.log_times_ns for t in drawn])))
    print(metrics_note)
    rec.log("/info", rr.TextDocument(_info_markdown(bag, contents, tracks, drawn, n_frames, notes),
                                     media_type=rr.MediaType.MARKDOWN), static=True)
    have = {"system": bool(drawn), "plots": bool(drawn), "actions": have_actions,
            "reward": with_reward, "state": state, "returns": return_entities, "risk": risk_entities,
            "curve_name": curve_name(curve), "risk_tab": getattr(args, "risk_tab", "table"), "metrics": metrics_tab}
    rec.send_blueprint(blueprint(rrb, env_ids, kind or "CartPole", max_length, have,
                                 timeline="bag_time" if indexed else "frame"))
    rec.flush()
    rec.disconnect()  # finishes the .rrd (footer) before anyone opens it

    steps = sum(len(t.steps) for t in drawn)
    print(f"replayed {len(tracks)} episode(s), {steps} steps in {n_frames} frames"
          f"{'' if have_actions or not drawn else ' (no actions recorded)'}; "
          f"{len(return_entities)} return series; risk table: "
          + (f"{len(table.rows)} pole length(s) from the "
             + ("evaluator's RiskReport" if table.source == "report" else "replayed eval episodes")
             if table.rows else "no eval episodes"))
    for length, (key, ret) in sorted(worst.items()):
        where = f"frame {first_frames[key]}" if key in first_frames else "not drawn"
        print(f"  worst counted eval episode at {length:g} m: episode {key[2]}"
              f"{f' (env {key[1]})' if key[1] else ''}, return {ret:g} ({where})")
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
    for (_, env_id, episode), record in contents.incomplete.items():   # the recorder's own list
        notes.append(f"incomplete episode: env {env_id} episode {episode}: {record.get('missing', '?')} "
                     "missing in the bag; drawn as far as recorded, not counted as a whole episode.")
    unfinished = [t for t in tracks if not t.finished and not contents.truncated and t.key not in contents.incomplete]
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
             "`episode` (jump to an episode), `bag_time`",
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
        # SIGTERM, not SIGINT: started from a background job, the viewer inherits SIGINT as
        # ignored and a SIGINT would only run into the timeout (the 5-10 s stop of --web);
        # the viewer exits on SIGTERM in well under 0.1 s
        try:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(timeout=2)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        except ProcessLookupError:
            pass
        print("viewer stopped")
        return 0
    finally:
        signal.signal(signal.SIGTERM, previous)
