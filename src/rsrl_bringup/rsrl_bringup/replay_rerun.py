"""Logging a replay to Rerun: the drawn system, the step plots, the learning curve, the risk
table and charts, and the ``/info`` page."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from . import drawing
from . import drawing_continuous as dc
from .replay_episodes import EpisodeTrack
from .replay_risk import POLE_LENGTH, RiskTable, format_value, recorded_return

MUJOCO_KINDS = ("InvertedPendulum", "InvertedDoublePendulum", "Hopper")
DRAWN_KINDS = ("CartPole", "Acrobot", "Pendulum") + MUJOCO_KINDS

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
    actions: np.ndarray  # [R] (discrete) or [R, A] (continuous); NaN: none applied
    pole_lengths: np.ndarray
    captions: List[str]


def parameter_caption(kind: str, parameter: Tuple[str, str], value: float) -> str:
    """What the caption says of the physical parameter swept: "half length 0.500 m" (CartPole's
    pole length), "link 1 1.000 m" (Acrobot's), "m 0.800 kg", "pole_mass 5.02 kg"."""
    name, unit = parameter
    if name == POLE_LENGTH:
        name = {"CartPole": "half length", "Acrobot": "link 1", "Pendulum": "l"}.get(kind, "pole length")
    return f"{name} {format_value(value, unit) if not math.isnan(value) else '?'}"


def step_rows(tracks: Sequence[EpisodeTrack], parameter: Tuple[str, str] = (POLE_LENGTH, "m")) -> StepRows:
    """Concatenate the tracks (all of one environment) in the given order; the captions name
    the episode, the step and the value of ``parameter`` (name, unit) the episode ran with."""
    def cat(get, dtype=None):
        return np.concatenate([np.asarray(get(t), dtype=dtype) for t in tracks])

    captions = []
    for t in tracks:
        mode = f" ({t.mode})" if t.mode else ""
        what = parameter_caption(t.kind, parameter, t.value(parameter[0]))
        captions += [f"episode {t.episode}{mode} · step {s} · {what}" for s in t.steps]
    return StepRows(
        env_id=tracks[0].env_id, kind=tracks[0].kind,
        episodes=cat(lambda t: np.full(len(t.steps), t.episode), np.int64),
        steps=cat(lambda t: t.steps, np.int64), frames=cat(lambda t: t.frames, np.int64),
        log_times_ns=cat(lambda t: t.log_times_ns, np.int64),
        observations=np.concatenate([t.observations for t in tracks], axis=0),
        rewards=cat(lambda t: t.rewards, np.float64),
        returns_so_far=cat(lambda t: np.cumsum(t.rewards), np.float64),
        actions=np.concatenate([np.asarray(t.actions, np.float64) for t in tracks], axis=0),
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


def mujoco_geoms(kind: str):
    """drawing_continuous.Geoms of a MuJoCo task's model (built once per kind)."""
    return _mujoco_task(kind)[1]


_MUJOCO_TASKS: Dict[str, tuple] = {}


def _mujoco_task(kind: str):
    if kind not in _MUJOCO_TASKS:
        from rsrl_env_node import mujoco_tasks  # imports mujoco and gymnasium: only for these kinds

        env = mujoco_tasks.make_task(kind)
        _MUJOCO_TASKS[kind] = (env, dc.geoms_of(env.model))
    return _MUJOCO_TASKS[kind]


def mujoco_poses(kind: str, observations, steps) -> Tuple[np.ndarray, np.ndarray]:
    """Body poses (xpos [R, B, 3], xquat [R, B, 4]) of recorded MuJoCo observations: qpos from
    the observation (drawing_continuous.qpos_from_observation), then MuJoCo's forward
    kinematics. Geometry only: the masses, gravity and friction in force do not move a body."""
    import mujoco

    env, _ = _mujoco_task(kind)
    model, data = env.model, env.data
    qpos = dc.qpos_from_observation(kind, observations, steps)
    xpos = np.zeros((len(qpos), model.nbody, 3))
    xquat = np.zeros((len(qpos), model.nbody, 4))
    for i, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        xpos[i], xquat[i] = data.xpos, data.xquat
    return xpos, xquat


def log_static_scene(rec, rr, env_id: int, kind: str, rows: Optional[StepRows] = None) -> None:
    """The parts of the drawing that never move, and the styles of the moving ones.

    2D kinds go through drawing.to_view (Rerun's 2D y axis points down). The colours are
    mid-tones that read on the dark and the light theme alike; draw_order stacks track < cart <
    pole < axle. The MuJoCo tasks are 3D (z up); ``rows`` (the steps to be drawn) centre
    Hopper's floor on where it goes.
    """
    root = f"/system/env_{env_id}"
    if kind in MUJOCO_KINDS:
        centre, half = (0.0, 0.0), 1.5
        if kind == "Hopper" and rows is not None and len(rows.steps):
            x = dc.qpos_from_observation(kind, rows.observations, rows.steps)[:, 0]
            centre, half = ((float(x.min()) + float(x.max())) / 2, 0.0), max(1.5, (float(np.ptp(x)) / 2 + 1.0))
        dc.log_mujoco_static(rec, rr, root, mujoco_geoms(kind), centre, half)
        rec.log(f"{root}/caption", rr.Points3D.from_fields(
            radii=[0.001], colors=[CAPTION_COLOUR], show_labels=True), static=True)
        return
    if kind == "Pendulum":
        rec.log(f"{root}/rod", rr.LineStrips2D.from_fields(
            radii=[dc.PENDULUM_ROD_WIDTH / 2], colors=[dc.PENDULUM_ROD_COLOUR], draw_order=2.0), static=True)
        rec.log(f"{root}/axle", rr.Points2D.from_fields(
            radii=[dc.PENDULUM_AXLE_RADIUS], colors=[dc.PENDULUM_AXLE_COLOUR], draw_order=3.0), static=True)
        rec.log(f"{root}/torque", rr.LineStrips2D.from_fields(
            radii=[0.015], colors=[dc.PENDULUM_TORQUE_COLOUR], draw_order=4.0), static=True)
    elif kind == "CartPole":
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


def caption_position(kind: str, max_length: float = 1.0) -> np.ndarray:
    """Where the caption goes, in view coordinates: below everything that moves (Pendulum:
    below the reach of a rod ``max_length`` long)."""
    if kind == "CartPole":
        return drawing.to_view([0.0, -drawing.CAPTION_DEPTH])
    if kind == "Pendulum":
        return drawing.to_view([0.0, -dc.pendulum_extent(max_length) + 0.2])
    (x0, _), (y0, _) = drawing.acrobot_extent(1.0)
    return drawing.to_view([0.0, y0 + 0.15])  # under the lowest reach of the links


def log_system(rec, rr, rows: StepRows, times: Optional[list] = None) -> None:
    """One drawing per recorded step (view coordinates, see drawing.to_view); ``times``: the
    rows' time columns (default: the replay's four timelines)."""
    root = f"/system/env_{rows.env_id}"
    times = _time_columns(rr, rows) if times is None else times
    if rows.kind in MUJOCO_KINDS:
        xpos, xquat = mujoco_poses(rows.kind, rows.observations, rows.steps)
        dc.log_mujoco_columns(rec, rr, root, mujoco_geoms(rows.kind), xpos, xquat, times)
        # the caption: above the bodies' reach (a floor would hide it below), over the cart's
        # or Hopper's torso's x (they move)
        top = {"InvertedPendulum": 0.9, "InvertedDoublePendulum": 1.5, "Hopper": 1.9}[rows.kind]
        spot = np.stack([xpos[:, 1, 0], np.zeros(len(xpos)), np.full(len(xpos), top)], axis=1)
        rec.send_columns(f"{root}/caption", indexes=times,
                         columns=rr.Points3D.columns(positions=spot, labels=rows.captions))
        return
    if rows.kind == "Pendulum":
        theta = dc.pendulum_angle(rows.observations)
        lengths = np.where(np.isnan(rows.pole_lengths), 1.0, rows.pole_lengths)
        pivot, tip = dc.pendulum_points(theta, lengths)
        rec.send_columns(f"{root}/rod", indexes=times, columns=rr.LineStrips2D.columns(
            strips=drawing.to_view(np.stack([pivot, tip], axis=1))))
        rec.send_columns(f"{root}/axle", indexes=times,
                         columns=rr.Points2D.columns(positions=drawing.to_view(pivot)))
        torque = np.asarray(rows.actions, np.float64).reshape(len(rows.steps), -1)[:, 0]
        # no torque (none applied, the last step): a strip of one point, nothing to see
        arrows = [drawing.to_view(dc.pendulum_torque_arrow(u)) if not math.isnan(u) and u != 0.0
                  else np.zeros((1, 2)) for u in torque]
        rec.send_columns(f"{root}/torque", indexes=times, columns=rr.LineStrips2D.columns(strips=arrows))
        spot = np.tile(caption_position(rows.kind, float(np.nanmax(lengths))), (len(rows.steps), 1))
        rec.send_columns(f"{root}/caption", indexes=times,
                         columns=rr.Points2D.columns(positions=spot, labels=rows.captions))
        return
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


STATE_SIGNALS = {  # kind: (entity leaf, view name), see state_signal
    "CartPole": ("pole_angle", "pole angle [deg] (falls at +-12)"),
    "Acrobot": ("tip_height", "tip height [m] (goal 1 m)"),
    "Pendulum": ("angle", "angle from upright [deg]"),
    "InvertedPendulum": ("pole_angle", "pole angle [deg] (falls at +-11.5)"),
    "InvertedDoublePendulum": ("pole_angle", "lower pole angle [deg]"),
    "Hopper": ("torso_height", "torso height [m] (falls below 0.7)"),
}


def state_signal(rows: StepRows) -> Tuple[str, str, np.ndarray]:
    """(entity leaf, view name, values): the one state variable that tells how an episode goes:
    CartPole's pole angle (the episode ends at +-12 degrees), Acrobot's tip height (goal 1 m),
    Pendulum's angle from upright, the MuJoCo pendulums' (lower) pole angle, Hopper's torso height."""
    leaf, name = STATE_SIGNALS.get(rows.kind, STATE_SIGNALS["CartPole"])
    obs = rows.observations
    if rows.kind == "CartPole":
        return leaf, name, np.degrees(obs[:, 2])
    if rows.kind == "Pendulum":
        return leaf, name, np.degrees(dc.pendulum_angle(obs))
    if rows.kind in MUJOCO_KINDS:
        qpos = dc.qpos_from_observation(rows.kind, obs, rows.steps)
        return leaf, name, (qpos[:, 1] if rows.kind == "Hopper" else np.degrees(qpos[:, 1]))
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
    actions = np.asarray(rows.actions, np.float64)
    has = ~np.isnan(actions) if actions.ndim == 1 else ~np.isnan(actions).any(axis=1)
    if with_actions and has.any():
        # Off: zoomed out, Rerun would average 0/1 pushes into a flat 0.5
        size = 1 if actions.ndim == 1 else actions.shape[1]
        names = [f"env {rows.env_id}"] if size == 1 else [f"env {rows.env_id} a{j}" for j in range(size)]
        rec.log(f"{root}/action", rr.SeriesLines(
            names=names, aggregation_policy="Off", interpolation_mode="StepAfter"), static=True)
        rec.send_columns(f"{root}/action", indexes=_time_columns(rr, rows, has),
                         columns=rr.Scalars.columns(scalars=actions[has]))


def length_groups(lengths: Sequence[float], parameter: Tuple[str, str] = (POLE_LENGTH, "m")) -> Dict[float, Tuple[str, str]]:
    """{value: (entity name, legend name)} of the swept parameter (name, unit): "l_0.300",
    "l = 0.300 m" for the pole length, "m_0.800", "m = 0.800 kg" for another; binned when
    there are many distinct values."""
    name, unit = parameter
    symbol = "l" if name == POLE_LENGTH else name
    leaf = symbol if name == POLE_LENGTH else "".join(c if c.isalnum() or c == "_" else "_" for c in name)
    tail = f" {unit}" if unit else ""
    distinct = sorted({round(float(v), 3) for v in lengths if not math.isnan(v)})
    out: Dict[float, Tuple[str, str]] = {}
    if len(distinct) <= MAX_LENGTH_GROUPS:
        for v in lengths:
            r = round(float(v), 3)
            out[v] = ((f"{leaf}_{r:.3f}", f"{symbol} = {r:.3f}{tail}") if not math.isnan(v)
                      else (f"{leaf}_unknown", f"{symbol} = ?"))
        return out
    edges = np.linspace(distinct[0], distinct[-1], 9)  # 8 equal-width bins
    for v in lengths:
        if math.isnan(v):
            out[v] = (f"{leaf}_unknown", f"{symbol} = ?")
            continue
        b = min(int(np.searchsorted(edges, v, side="right")) - 1, 7)
        out[v] = (f"{leaf}_{edges[b]:.3f}_{edges[b + 1]:.3f}", f"{symbol} in [{edges[b]:.3f}, {edges[b + 1]:.3f}]{tail}")
    return out


def length_colour(fraction: float) -> Tuple[int, int, int]:
    """A ramp blue -> teal -> green -> amber -> coral (pole length), without matplotlib: no
    stop is so dark that it vanishes on the dark theme or so pale that it does on the light one."""
    stops = np.array([(66, 146, 255), (0, 190, 170), (120, 200, 60), (240, 180, 30), (240, 90, 70)], float)
    f = min(max(float(fraction), 0.0), 1.0) * (len(stops) - 1)
    i = min(int(f), len(stops) - 2)
    c = stops[i] + (stops[i + 1] - stops[i]) * (f - i)
    return tuple(int(round(v)) for v in c)


def log_returns(rec, rr, tracks: Sequence[EpisodeTrack], with_frames: bool,
                parameter: Tuple[str, str] = (POLE_LENGTH, "m")) -> List[str]:
    """The learning curve: one point per episode, a series per (mode, value of the swept
    ``parameter``), on the ``episode`` and ``bag_time`` timelines and, in a full replay,
    ``frame`` (its last step)."""
    value = {id(t): t.value(parameter[0]) for t in tracks}
    groups = length_groups(list(value.values()), parameter)
    lengths = [v for v in value.values() if not math.isnan(v)]
    lo, hi = (min(lengths), max(lengths)) if lengths else (0.0, 1.0)
    entities: Dict[str, List[EpisodeTrack]] = {}
    for t in tracks:
        entity = f"/returns/{t.mode or 'unknown'}/{groups[value[id(t)]][0]}"
        entities.setdefault(entity, []).append(t)
    for entity, members in sorted(entities.items()):
        mid = value[id(members[0])]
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
        table.rows, table.alphas, title, trained_at, values=[table.value(r) for r in table.rows],
        label=table.label, unit=table.unit), media_type="image/png"), static=True)
    alpha = min(table.alphas)
    i = list(table.alphas).index(alpha)
    returns = {}
    for r in table.rows:
        vals = [v for k in table.counted.get(table.key(r), [])
                if (v := recorded_return(contents, k)) is not None]
        if vals:
            returns[table.value(r)] = vals
    if not returns:
        return ["/risk/table", "/risk/chart"]
    shown = "pole length" if table.parameter == POLE_LENGTH else table.parameter
    rec.log("/risk/distribution", rr.EncodedImage(contents=replay_charts.distribution_png(
        returns, alpha, {table.value(r): r["cvar"][i] for r in table.rows},
        {table.value(r): r["value_at_risk"][i] for r in table.rows},
        f"return per {shown}, the episodes each row counts ({title})",
        label=table.label if table.parameter != POLE_LENGTH else "pole half length [m]", unit=table.unit),
        media_type="image/png"), static=True)
    return ["/risk/table", "/risk/chart", "/risk/distribution"]


def curve_name(tracks: Sequence[EpisodeTrack], parameter: Tuple[str, str] = (POLE_LENGTH, "m")) -> str:
    """The learning curve's title, which says what the colours mean (a legend would cover it)."""
    name, unit = parameter
    lengths = sorted({round(v, 3) for t in tracks if t.mode == "eval"
                      and not math.isnan(v := t.value(name))})
    tail = f" {unit}" if unit else ""
    shown = "pole length" if name == POLE_LENGTH else name
    colours = (f"eval ● by {shown}, blue {lengths[0]:g}{tail} → red {lengths[-1]:g}{tail}"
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
             "the recorded LINK_LENGTH_1, link 2 is 1 m; Pendulum's rod is the recorded `l` long "
             "(gymnasium always draws 1 m), theta = 0 up; the MuJoCo tasks' bodies are placed by "
             "MuJoCo's kinematics from the recorded observation (Hopper's x, not observed, is "
             "integrated from its x velocity)"]
    if notes:
        lines += ["", "## Notes", ""] + [f"* {n}" for n in notes]
    return "\n".join(lines) + "\n"
