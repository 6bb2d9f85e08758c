"""Logging a replay to Rerun: the drawn system, the step plots, the learning curve, the risk
table and charts, and the ``/info`` page."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from . import drawing
from .replay_episodes import EpisodeTrack
from .replay_risk import RiskTable, length_key, recorded_return

MAX_LENGTH_GROUPS = 12  # more distinct pole lengths than this are binned for the returns plot

# gymnasium's colours, except the cart and track: gymnasium's black disappears on Rerun's dark
# theme, so they are mid-greys that read on both themes
CART_COLOUR = (120, 130, 150)
TRACK_COLOUR = (150, 150, 150)
CAPTION_COLOUR = (150, 150, 150)
POLE_COLOUR = (202, 152, 101)
AXLE_COLOUR = (129, 132, 203)
LINK_COLOUR = (0, 204, 204)
JOINT_COLOUR = (204, 204, 0)
TRAIN_COLOUR = (170, 170, 170)  # the learning curve's training episodes; eval ones: length_colour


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


def length_colour(fraction: float) -> Tuple[int, int, int]:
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
        rec.log(entity, rr.SeriesPoints(colors=[length_colour(frac) if mode == "eval" else TRAIN_COLOUR],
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
        vals = [v for k in table.counted.get(length_key(r["pole_length"]), [])
                if (v := recorded_return(contents, k)) is not None]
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


def info_markdown(bag, contents, tracks, drawn, n_frames, notes) -> str:
    """The ``/info`` page: what was replayed, and the notes on what was missing or cut off."""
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
