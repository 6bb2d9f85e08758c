"""Read an rsrl MCAP bag back into plain Python (no rclpy), including crash-truncated bags.

::

    contents = read_bag("bags/rsrl_20250101-120000_000000.mcap")
    contents.truncated            # True if the file has no footer (writer killed)
    contents.runs                 # the env node runs recorded (rsrl_run metadata records)
    for (run_id, env_id, episode), ep in contents.episodes.items():
        ep.steps, ep.rewards, ep.actions, ep.pole_length, ep.summary, ep.finished
    contents.returns_by_pole_length(mode="eval")   # {pole_length: [returns]}

The file is read front to back with mcap's streaming reader (``mcap.stream_reader.StreamReader``,
the engine of ``mcap.reader.NonSeekingReader``) and decoded with
``mcap_ros2.decoder.DecoderFactory``. That reader needs no summary or footer, so a bag whose
writer was killed is read up to its last complete record; the cut-off tail surfaces as
``EndOfFile`` or ``struct.error`` inside mcap, which is caught here and reported as
``contents.truncated`` (``strict=True`` raises :class:`TruncatedBagError` instead, with the
readable prefix attached). mcap's *seeking* reader (what ``mcap.reader.make_reader`` returns for
a file) cannot open such a file at all: it starts by reading the footer from the end.

A truncated bag opens in this reader, but NOT in Rerun 0.41 ("MCAP summary is missing or
corrupt") and not in mcap's seeking reader: :func:`recover_bag` copies the readable prefix into a
new, properly finished MCAP file (summary, indexes, footer) that both open.

Errors: :class:`NotMcapError` (not an MCAP file), :class:`NotRsrlBagError` (an MCAP file with no
rsrl channels), :class:`TruncatedBagError` (strict mode only); all derive from
:class:`BagReadError`.
"""
from __future__ import annotations

import os
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Collection, Dict, List, Optional, Tuple, Union

from mcap.exceptions import McapError
from mcap.records import Channel, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory

from . import ros2_schemas as schemas
from .bag_writer import (
    INCOMPLETE_METADATA_NAME,
    LIBRARY,
    RSRL_METADATA_NAME,
    RUN_METADATA_NAME,
    split_set_files,
    to_plain,
)

_ZSTD_ERRORS: Tuple[type[Exception], ...] = ()
try:  # the tail of a cut-off zstd chunk
    from zstandard import ZstdError
    _ZSTD_ERRORS = (ZstdError,)
except ImportError:  # pragma: no cover
    pass

MCAP_MAGIC = b"\x89MCAP0\r\n"
_READ_ERRORS: Tuple[type[Exception], ...] = (McapError, struct.error, ValueError, EOFError) + _ZSTD_ERRORS

PathLike = Union[str, os.PathLike]


class BagReadError(Exception):
    """Base of the bag reading errors; ``path`` names the file."""

    def __init__(self, message: str, path: PathLike = ""):
        super().__init__(message)
        self.path = str(path)


class NotMcapError(BagReadError):
    """The file is not an MCAP file (wrong magic bytes)."""


class NotRsrlBagError(BagReadError):
    """An MCAP file, but not an rsrl recording (no rsrl_msgs channels)."""


class TruncatedBagError(BagReadError):
    """The bag ends without its footer (strict mode); ``contents`` holds the readable prefix."""

    def __init__(self, message: str, path: PathLike, contents: BagContents):
        super().__init__(message, path)
        self.contents = contents


@dataclass
class RecordedEpisode:
    """Everything recorded about one (run_id, env_id, episode).

    ``run_id`` is the env node's run (rsrl_common.run_id); 0 in bags recorded before run ids.
    """

    env_id: int
    episode: int
    run_id: int = 0
    env_kind: str = ""
    steps: List[int] = field(default_factory=list)  # EnvStep.step, in file order
    observations: List[List[float]] = field(default_factory=list)
    rewards: List[float] = field(default_factory=list)  # 0 at step 0
    step_log_times_ns: List[int] = field(default_factory=list)
    terminated: bool = False
    truncated: bool = False
    pole_length: Optional[float] = None
    action_steps: List[int] = field(default_factory=list)  # Action.step for each action
    actions: List[int] = field(default_factory=list)  # discrete kinds: Action.action
    # continuous kinds: Action.action_values, one [action size] row per entry of action_steps
    # (then ``actions`` stays empty)
    action_values: List[List[float]] = field(default_factory=list)
    # the physical parameters in force (EnvStep.parameter_names/values of the episode's first
    # recorded step, else its EpisodeSummary's); empty in bags recorded before they existed
    parameters: Dict[str, float] = field(default_factory=dict)
    summary: Optional[Dict[str, Any]] = None  # the EpisodeSummary as a dict

    @property
    def finished(self) -> bool:
        """Ended in a terminal or truncated step (an EnvStep flag was recorded)."""
        return self.terminated or self.truncated

    @property
    def episode_return(self) -> float:
        """Sum of the recorded rewards (undiscounted return)."""
        return float(sum(self.rewards))

    @property
    def length(self) -> int:
        """Number of actions applied: the largest recorded step."""
        return max(self.steps) if self.steps else 0


@dataclass
class BagContents:
    """A bag read back. ``episodes`` is keyed by (run_id, env_id, episode) in order of first
    appearance; ``runs`` lists the env node runs the bag recorded (``rsrl_run`` metadata)."""

    path: str
    episodes: Dict[Tuple[int, int, int], RecordedEpisode] = field(default_factory=dict)
    runs: List[Dict[str, str]] = field(default_factory=list)
    risk_reports: List[Dict[str, Any]] = field(default_factory=list)
    topics: Dict[str, str] = field(default_factory=dict)  # topic -> schema name
    channel_metadata: Dict[str, Dict[str, str]] = field(default_factory=dict)  # topic -> metadata
    metadata: Dict[str, Dict[str, str]] = field(default_factory=dict)  # MCAP metadata records
    message_counts: Dict[str, int] = field(default_factory=dict)  # topic -> messages read
    profile: str = ""
    library: str = ""
    truncated: bool = False
    truncation_error: Optional[str] = None
    readable_bytes: int = 0  # offset just after the last complete record read
    file_size: int = 0  # of the (last) file read, when its reading started
    parts: List[str] = field(default_factory=list)  # the files of a split recording, in order
    still_being_written: bool = False  # the file grew while it was read (a recorder is on it)
    problems: List[str] = field(default_factory=list)  # undecodable messages, reused keys, ...
    # episodes the recorder listed as not whole (rsrl_incomplete_episode records): key -> record,
    # whose "missing" says what the bag lacks; the summary's fields are in the record, not a message
    incomplete: Dict[Tuple[int, int, int], Dict[str, str]] = field(default_factory=dict)

    @property
    def message_count(self) -> int:
        return sum(self.message_counts.values())

    @property
    def run_ids(self) -> List[int]:
        """The run ids of the recorded episodes, in order of first appearance."""
        return list(dict.fromkeys(key[0] for key in self.episodes))

    def unfinished_episodes(self) -> Dict[Tuple[int, int, int], str]:
        """Episodes without a recorded last step, each with why: ``"abandoned"`` when a later
        episode of the same (run, env) follows in the bag (an /env/reset, or the agent's
        restart, ended it early), else ``"cut off"`` (the recording ended during it: a
        truncated bag, a stop mid-episode, or a bag still being written). Episodes the
        recorder listed as incomplete are ``"incomplete: <what is missing>"``."""
        latest: Dict[Tuple[int, int], int] = {}
        for run_id, env_id, episode in self.episodes:
            latest[(run_id, env_id)] = max(episode, latest.get((run_id, env_id), episode))
        out = {key: ("abandoned" if key[2] < latest[key[:2]] else "cut off")
               for key, ep in self.episodes.items() if not ep.finished}
        for key, record in self.incomplete.items():
            out[key] = f"incomplete: {record.get('missing', '?')}"
        return out

    def episodes_of(self, env_id: int, episode: int) -> List[RecordedEpisode]:
        """Every recorded (env_id, episode), one per run that has it, in bag order."""
        return [ep for (_, e, k), ep in self.episodes.items() if (e, k) == (env_id, episode)]

    def finished_episodes(self, mode: Optional[str] = None) -> List[RecordedEpisode]:
        """Episodes with a recorded last step (and, if ``mode`` is given, a summary of that mode)."""
        out = []
        for ep in self.episodes.values():
            if not ep.finished:
                continue
            if mode is not None and (ep.summary is None or ep.summary.get("mode") != mode):
                continue
            out.append(ep)
        return out

    def returns_by_pole_length(self, mode: Optional[str] = None) -> Dict[float, List[float]]:
        """{pole length: returns of the finished episodes}, sorted by pole length.

        The return is EpisodeSummary.episode_return when the summary was recorded, else the
        sum of the recorded rewards.
        """
        groups: Dict[float, List[float]] = {}
        for ep in self.finished_episodes(mode):
            length = ep.pole_length if ep.pole_length is not None else (
                ep.summary or {}).get("pole_length", float("nan"))
            ret = ep.summary["episode_return"] if ep.summary else ep.episode_return
            groups.setdefault(float(length), []).append(float(ret))
        return dict(sorted(groups.items()))


def _episode(contents: BagContents, run_id: int, env_id: int, episode: int) -> RecordedEpisode:
    key = (int(run_id), int(env_id), int(episode))
    ep = contents.episodes.get(key)
    if ep is None:
        ep = contents.episodes[key] = RecordedEpisode(run_id=key[0], env_id=key[1], episode=key[2])
    return ep


def _run_id(msg: Dict[str, Any]) -> int:
    return int(msg.get("run_id", 0) or 0)  # bags recorded before run ids: run 0


def _add_env_step(contents: BagContents, msg: Dict[str, Any], log_time: int) -> None:
    dim = int(msg.get("observation_size") or 0)
    obs = msg.get("observation") or []
    kind = (msg.get("header") or {}).get("frame_id", "")
    run_id = _run_id(msg)
    for i, env_id in enumerate(msg.get("env_id") or []):
        ep = _episode(contents, run_id, env_id, msg["episode"][i])
        step = int(msg["step"][i])
        if ep.finished and step == 0:
            contents.problems.append(
                f"episode key {(ep.run_id, ep.env_id, ep.episode)} seen again after it ended "
                + ("(a bag from before run ids: environment node restarted?)" if not run_id
                   else "(two env nodes with one run id?)") + "; steps appended to the same record"
            )
        ep.env_kind = ep.env_kind or kind
        ep.steps.append(step)
        ep.observations.append([float(v) for v in obs[i * dim:(i + 1) * dim]])
        ep.rewards.append(float(msg["reward"][i]))
        ep.step_log_times_ns.append(int(log_time))
        ep.terminated = ep.terminated or bool(msg["terminated"][i])
        ep.truncated = ep.truncated or bool(msg["truncated"][i])
        if ep.pole_length is None:
            ep.pole_length = float(msg["pole_length"][i])
        if not ep.parameters:
            ep.parameters = _parameter_row(msg, i, len(msg["env_id"]))


def _parameter_row(msg: Dict[str, Any], i: int, n: int) -> Dict[str, float]:
    """Entry i's {name: value} of a message with parameter_names and row-major parameter_values
    [n x names] ({} when the message has none or the sizes do not fit)."""
    names = list(msg.get("parameter_names") or [])
    values = list(msg.get("parameter_values") or [])
    if not names or len(values) != n * len(names):
        return {}
    return {str(k): float(v) for k, v in zip(names, values[i * len(names):(i + 1) * len(names)])}


def _add_action(contents: BagContents, msg: Dict[str, Any]) -> None:
    run_id = _run_id(msg)
    env_ids = list(msg.get("env_id") or [])
    discrete = list(msg.get("action") or [])
    values = list(msg.get("action_values") or [])
    size = len(values) // len(env_ids) if env_ids and not discrete else 0
    if env_ids and not discrete and (not values or len(values) != size * len(env_ids)):
        contents.problems.append(f"an Action with {len(env_ids)} entries and neither `action` nor "
                                 f"whole rows of `action_values` ({len(values)} values); not read")
        return
    for i, env_id in enumerate(env_ids):
        ep = _episode(contents, run_id, env_id, msg["episode"][i])
        ep.action_steps.append(int(msg["step"][i]))
        if discrete:
            ep.actions.append(int(discrete[i]))
        else:  # a continuous kind (Pendulum, the MuJoCo tasks)
            ep.action_values.append([float(v) for v in values[i * size:(i + 1) * size]])


def _add_summary(contents: BagContents, msg: Dict[str, Any]) -> None:
    ep = _episode(contents, _run_id(msg), msg["env_id"], msg["episode"])
    ep.summary = msg
    if ep.pole_length is None:
        ep.pole_length = float(msg["pole_length"])
    if not ep.parameters:
        ep.parameters = _parameter_row(msg, 0, 1)


def read_bag(path: PathLike, *, strict: bool = False,
             topics: Optional[Collection[str]] = None, whole_set: bool = True) -> BagContents:
    """Read an rsrl bag; see the module docstring. ``strict`` raises on a truncated file.

    ``topics``: decode only the messages on these topics (exact names); the others are still
    counted in ``message_counts`` and listed in ``topics``. None reads every topic.
    ``whole_set``: a recording split into parts (bag_writer.SplitBagWriter: ``<stem>.mcap``,
    ``<stem>.part-2.mcap``, ...) is read as one, given its first file; ``contents.parts`` lists
    the files read. An episode split across two parts is joined by its key.
    """
    files = split_set_files(path) if whole_set else [Path(path)]
    contents: Optional[BagContents] = None
    for file in files:
        contents = _read_file(file, topics, contents)
    assert contents is not None
    contents.parts = [str(f) for f in files]
    if contents.truncated and strict:
        raise TruncatedBagError(contents.truncation_error or "truncated", files[-1], contents)
    return contents


def _read_file(path: PathLike, topics: Optional[Collection[str]],
               contents: Optional[BagContents]) -> BagContents:
    """Read one file into ``contents`` (a new BagContents if None)."""
    only = None if topics is None else frozenset(topics)
    p = Path(path)
    size = p.stat().st_size
    if contents is None:
        contents = BagContents(path=str(p), file_size=size)
    else:
        contents.file_size = size
    factory = DecoderFactory()
    schemas_by_id: Dict[int, Schema] = {}
    channels: Dict[int, Channel] = {}
    footer_seen = False
    with open(p, "rb") as f:
        head = f.read(len(MCAP_MAGIC))
        if head != MCAP_MAGIC:
            raise NotMcapError(
                f"{str(p)!r} is not an MCAP file: it starts with {head!r}, not the MCAP magic "
                f"{MCAP_MAGIC!r}" + (" (the file is empty)" if size == 0 else ""),
                p,
            )
        f.seek(0)
        contents.readable_bytes = len(MCAP_MAGIC)
        reader = StreamReader(f, skip_magic=False, validate_crcs=True)
        try:
            for record in reader.records:
                contents.readable_bytes = f.tell()
                if isinstance(record, Header):
                    contents.profile, contents.library = record.profile, record.library
                elif isinstance(record, Metadata) and record.name == INCOMPLETE_METADATA_NAME:
                    m = record.metadata
                    key = (int(m.get("run_id", 0)), int(m.get("env_id", 0)), int(m.get("episode", 0)))
                    contents.incomplete[key] = dict(m)
                elif isinstance(record, Metadata) and record.name == RUN_METADATA_NAME:
                    if record.metadata.get("run_id") not in {r.get("run_id") for r in contents.runs}:
                        contents.runs.append(dict(record.metadata))  # each part repeats them
                elif isinstance(record, Metadata):
                    contents.metadata[record.name] = dict(record.metadata)
                elif isinstance(record, Schema):
                    schemas_by_id[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                    schema = schemas_by_id.get(record.schema_id)
                    contents.topics[record.topic] = schema.name if schema else ""
                    contents.channel_metadata[record.topic] = dict(record.metadata)
                elif isinstance(record, Message):
                    _handle_message(contents, record, channels, schemas_by_id, factory, only)
                elif isinstance(record, Footer):
                    footer_seen = True
            contents.readable_bytes = f.tell()
        except _READ_ERRORS as exc:
            contents.truncated = True
            size_now = p.stat().st_size
            if size_now != size or contents.readable_bytes > size:
                # A recorder is still appending: what looks like a cut is just where we caught up.
                contents.still_being_written = True
                contents.truncation_error = (
                    f"{str(p)!r} is still being written (it grew from {size} to {size_now} "
                    f"bytes while being read): read its first {contents.readable_bytes} bytes, "
                    f"{contents.message_count} messages; the episodes in progress at that point "
                    "are incomplete. Read it again once the recorder has closed it."
                )
            else:
                what = type(exc).__name__ + (f": {exc}" if str(exc) else "")
                contents.truncation_error = (
                    f"{str(p)!r} is truncated or damaged: reading stopped at byte "
                    f"{contents.readable_bytes} of {size} ({what}); no MCAP footer, so the writer "
                    f"did not close the bag (killed, or still recording?). Kept the "
                    f"{contents.message_count} messages before that point; an episode still in "
                    "progress there is incomplete."
                )
    if not footer_seen and not contents.truncated:  # cannot happen with StreamReader, but be sure
        contents.truncated = True
        contents.truncation_error = f"{str(p)!r} has no MCAP footer"

    rsrl_topics = [t for t, s in contents.topics.items()
                   if s.startswith(schemas.RSRL_PACKAGE + "/")]
    marked = RSRL_METADATA_NAME in contents.metadata or contents.library.startswith(LIBRARY)
    if not rsrl_topics and not (marked and contents.truncated):
        found = ", ".join(f"{t} [{s}]" for t, s in contents.topics.items()) or "no channels"
        raise NotRsrlBagError(
            f"{str(p)!r} is an MCAP file but not an rsrl bag: no {schemas.RSRL_PACKAGE} "
            f"channels (found {found})"
            + (f"; also {contents.truncation_error}" if contents.truncated else ""),
            p,
        )
    return contents


def _handle_message(contents: BagContents, record: Message, channels: Dict[int, Channel],
                    schemas_by_id: Dict[int, Schema], factory: DecoderFactory,
                    only: Optional[frozenset] = None) -> None:
    channel = channels.get(record.channel_id)
    if channel is None:
        contents.problems.append(f"message on unknown channel {record.channel_id}")
        return
    schema = schemas_by_id.get(channel.schema_id)
    name = schema.name if schema else ""
    contents.message_counts[channel.topic] = contents.message_counts.get(channel.topic, 0) + 1
    if name not in (schemas.ENV_STEP, schemas.ACTION, schemas.EPISODE_SUMMARY,
                    schemas.RISK_REPORT):
        return  # JointState and foreign topics: counted, not decoded
    if only is not None and channel.topic not in only:
        return  # deselected by the caller: counted, not decoded
    try:
        decoder = factory.decoder_for(channel.message_encoding, schema)
        if decoder is None:
            raise ValueError(f"no decoder for encoding {channel.message_encoding!r}")
        msg = to_plain(decoder(record.data))
    except Exception as exc:  # a bad message must not hide the rest of the bag
        contents.problems.append(
            f"could not decode a {name} message on {channel.topic} "
            f"(log time {record.log_time}): {type(exc).__name__}: {exc}"
        )
        return
    if name == schemas.ENV_STEP:
        _add_env_step(contents, msg, record.log_time)
    elif name == schemas.ACTION:
        _add_action(contents, msg)
    elif name == schemas.EPISODE_SUMMARY:
        _add_summary(contents, msg)
    else:
        contents.risk_reports.append(msg)


def recover_bag(src: PathLike, dst: Optional[PathLike] = None) -> Tuple[Path, int]:
    """Copy every complete record of a (truncated) bag into a new finished MCAP file.

    Schemas, channels (with their metadata), messages (same log/publish times and sequence
    numbers) and metadata records are copied verbatim, in file order, up to the first record
    that cannot be read. ``dst`` defaults to ``<src stem>.recovered.mcap`` beside ``src``; it must
    not exist (a bag is never overwritten). Returns (dst, number of messages copied).
    """
    from mcap.writer import CompressionType
    from mcap.writer import Writer as McapWriter

    s = Path(src)
    d = Path(dst) if dst is not None else s.with_name(s.stem + ".recovered.mcap")
    with open(s, "rb") as f:
        if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise NotMcapError(f"{str(s)!r} is not an MCAP file", s)
    try:
        out = open(d, "xb")
    except FileExistsError:
        raise FileExistsError(f"refusing to overwrite {str(d)!r}") from None
    copied = 0
    with out, open(s, "rb") as f:
        writer = McapWriter(out, compression=CompressionType.ZSTD)
        schema_ids: Dict[int, int] = {}
        channel_ids: Dict[int, int] = {}
        started = False
        try:
            for record in StreamReader(f, skip_magic=False, validate_crcs=True).records:
                if isinstance(record, Header):
                    writer.start(profile=record.profile, library=record.library)
                    started = True
                elif not started:
                    writer.start(profile="ros2")
                    started = True
                if isinstance(record, Schema):
                    schema_ids[record.id] = writer.register_schema(
                        record.name, record.encoding, record.data)
                elif isinstance(record, Channel):
                    channel_ids[record.id] = writer.register_channel(
                        record.topic, record.message_encoding,
                        schema_ids.get(record.schema_id, 0), dict(record.metadata))
                elif isinstance(record, Message) and record.channel_id in channel_ids:
                    writer.add_message(channel_ids[record.channel_id], record.log_time,
                                       record.data, record.publish_time, record.sequence)
                    copied += 1
                elif isinstance(record, Metadata):
                    writer.add_metadata(record.name, dict(record.metadata))
        except _READ_ERRORS:
            pass  # the cut-off tail
        if not started:
            writer.start(profile="ros2")
        writer.finish()
    return d, copied
