"""Reading an rsrl bag for `rsrl replay` and choosing what it draws: every episode, or through
the MCAP index only the time window that ``--episode`` needs."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np


class ReplayError(Exception):
    """Bad input: printed as one line, exit code 2."""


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
                    msg["parameter_values"] = _rows(msg.get("parameter_values"), len(msg["env_id"]), keep)
                    for name in ("env_id", "episode", "step", "reward", "terminated", "truncated",
                                 "pole_length"):
                        msg[name] = [msg[name][i] for i in keep]
                    bag_reader._add_env_step(contents, msg, message.log_time)
                else:
                    msg["action_values"] = _rows(msg.get("action_values"), len(msg["env_id"]), keep)
                    for name in ("env_id", "episode", "step"):
                        msg[name] = [msg[name][i] for i in keep]
                    if msg.get("action"):
                        msg["action"] = [msg["action"][i] for i in keep]
                    bag_reader._add_action(contents, msg)
    except (McapError, OSError, ValueError, KeyError):
        return None
    for key in wanted:
        ep = contents.episodes[key]
        if not ep.steps or min(ep.steps) != 0 or len(set(ep.steps)) != int(ep.summary["length"]) + 1:
            return None
    return contents


def _rows(values, n: int, keep: Sequence[int]) -> list:
    """The rows ``keep`` of a row-major [n x k] array given flat (empty stays empty)."""
    values = list(values or [])
    if not values or not n or len(values) % n:
        return values if not values else []
    k = len(values) // n
    return [v for i in keep for v in values[i * k:(i + 1) * k]]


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
    # float64 [T] (discrete kinds: the action index) or [T, A] (continuous kinds:
    # Action.action_values), NaN where no (applied) action was recorded
    actions: np.ndarray
    finished: bool
    episode_return: float
    end_time_ns: int = 0  # log time of the last recorded step (else the summary's stamp)
    frames: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    run_id: int = 0  # the env node's run (rsrl_common.run_id); episode counters restart per run
    parameters: Dict[str, float] = field(default_factory=dict)  # EnvStep.parameter_names/values

    @property
    def key(self) -> Tuple[int, int, int]:
        return self.run_id, self.env_id, self.episode

    def value(self, parameter: str) -> float:
        """The episode's value of a physical parameter (NaN when the bag does not say)."""
        if parameter in self.parameters:
            return float(self.parameters[parameter])
        return self.pole_length if parameter == "pole_length" else math.nan


def action_size(kind: str) -> int:
    """Action.action_values per entry of a continuous kind; 0 for discrete kinds."""
    from rsrl_common.env_spec import ALL_ENV_SPECS

    spec = ALL_ENV_SPECS.get(kind)
    return spec.action_size if spec is not None and spec.continuous_actions else 0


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
    summary = ep.summary or {}
    kind = ep.env_kind or {4: "CartPole", 6: "Acrobot"}.get(dim, "")
    last = int(steps[-1]) if len(steps) else -1
    size = max([len(a) for a in ep.action_values] or [action_size(kind)])
    applied: Dict[int, object] = {}
    if ep.action_values:  # continuous: a row of action_values per step
        for s, a in zip(ep.action_steps, ep.action_values):
            applied.setdefault(int(s), a if len(a) == size else [math.nan] * size)
    else:
        for s, a in zip(ep.action_steps, ep.actions):
            applied.setdefault(int(s), int(a))
    missing = [math.nan] * size if size else math.nan
    actions = np.array([applied.get(int(s), missing) if not (ep.finished and s == last)
                        else missing for s in steps], dtype=np.float64)
    if size:
        actions = actions.reshape(len(steps), size)
    length = ep.pole_length if ep.pole_length is not None else summary.get("pole_length", math.nan)
    ret = float(summary["episode_return"]) if "episode_return" in summary else float(rewards.sum())
    stamp = summary.get("header", {}).get("stamp", {})
    end = int(times[-1]) if len(times) else int(stamp.get("sec", 0)) * 10**9 + int(stamp.get("nanosec", 0))
    return EpisodeTrack(
        env_id=ep.env_id, episode=ep.episode, kind=kind, pole_length=float(length),
        mode=str(summary.get("mode", "")), steps=steps, observations=obs, rewards=rewards,
        log_times_ns=times, actions=actions, finished=ep.finished or bool(summary) and not len(steps),
        episode_return=ret, end_time_ns=end, run_id=ep.run_id, parameters=dict(ep.parameters or {}))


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


def assign_frames(tracks: Sequence[EpisodeTrack]) -> int:
    """Number the replayed EnvStep messages in recorded order (the ``frame`` timeline).

    The environments of one EnvStep share its log time, hence a frame; episodes left out by
    the selection leave no gaps. Returns the number of frames.
    """
    all_times = np.unique(np.concatenate([t.log_times_ns for t in tracks] or [np.zeros(0, np.int64)]))
    for t in tracks:
        t.frames = np.searchsorted(all_times, t.log_times_ns).astype(np.int64)
    return int(len(all_times))


@dataclass
class Selection:
    """The episodes one replay draws, and the bag contents they come from."""

    contents: Any  # rsrl_eval_node.bag_reader.BagContents
    indexed: bool  # read through the MCAP index: the unselected episodes are summaries only
    tracks: List[EpisodeTrack]  # the selected episodes
    drawn: List[EpisodeTrack]  # those of them with steps in the bag
    kind: str  # EnvStep.header.frame_id ("CartPole", "Pendulum", "Hopper", ...), "" when nothing is drawn
    n_frames: int

    @property
    def env_ids(self) -> List[int]:
        return sorted({t.env_id for t in self.drawn})

    @property
    def have_actions(self) -> bool:
        return any((~np.isnan(t.actions)).any() for t in self.drawn)

    def frame_times(self) -> Optional[np.ndarray]:
        """The log time of each frame (None when nothing is drawn)."""
        return np.unique(np.concatenate([t.log_times_ns for t in self.drawn])) if self.drawn else None


def select(bag: Path, episodes: Optional[Sequence[int]], env_ids: Optional[Sequence[int]],
           mode: Optional[str], topics: Optional[Sequence[str]]) -> Selection:
    """Read the bag (through the index when only some episodes are asked for) and choose."""
    contents = None
    if episodes and not topics and bag.is_file():
        contents = read_episodes_indexed(bag, episodes, env_ids)
    indexed = contents is not None
    if contents is None:
        contents = read(bag, topics)
    records = select_episodes(contents, episodes, env_ids, mode)
    if indexed:  # the other episodes were read as summaries only: not drawn
        records = [r for r in records if r.steps]
    tracks = [episode_track(r) for r in records]
    drawn = [t for t in tracks if len(t.steps)]
    kinds = sorted({t.kind for t in drawn if t.kind})
    if len(kinds) > 1:
        raise ReplayError(f"the selection mixes environments {kinds}; pick one with --env-id")
    kind = kinds[0] if kinds else ""
    if drawn and not kind:
        raise ReplayError("cannot tell the environment (EnvStep.header.frame_id names no kind "
                          "and the observation size is neither CartPole's 4 nor Acrobot's 6)")
    from .replay_rerun import DRAWN_KINDS
    if kind and kind not in DRAWN_KINDS:
        raise ReplayError(f"cannot draw environment kind {kind!r} (EnvStep.header.frame_id); "
                          f"the replay draws {', '.join(DRAWN_KINDS)}")
    return Selection(contents=contents, indexed=indexed, tracks=tracks, drawn=drawn, kind=kind,
                     n_frames=assign_frames(drawn))


def learning_curve(selection: Selection) -> List[EpisodeTrack]:
    """Every finished (or summarised) episode of the whole run, whatever is drawn. In a full read
    an episode that is not drawn gets one frame, the last one before its end."""
    drawn_by_key = {t.key: t for t in selection.drawn}
    curve = [drawn_by_key.get(k) or episode_track(r) for k, r in selection.contents.episodes.items()]
    curve = [t for t in curve if t.finished or t.mode]
    frame_times = selection.frame_times()
    if not selection.indexed and frame_times is not None:
        for t in curve:
            if t.key not in drawn_by_key:
                t.frames = np.array([max(int(np.searchsorted(frame_times, t.end_time_ns, "right")) - 1, 0)])
    return curve


def trained_length(curve: Sequence[EpisodeTrack], parameter: str = "pole_length") -> float:
    """The value of ``parameter`` (the pole length) in the training episodes, NaN unless they
    all share one."""
    values = {round(t.value(parameter), 6) for t in curve if t.mode == "train"}
    values = {v for v in values if not math.isnan(v)}
    return values.pop() if len(values) == 1 else math.nan
