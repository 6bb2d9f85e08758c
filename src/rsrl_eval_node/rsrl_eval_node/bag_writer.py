"""Record an rsrl run to MCAP (ROS 2 profile, CDR messages), crash-safe per episode. No rclpy.

What the evaluator node calls
-----------------------------
::

    writer = BagWriter.create_fresh("bags")             # or BagWriter(path); never overwrites
    writer.write_env_step(msg)          # every rsrl_msgs/EnvStep; also writes JointState per env
    writer.write_action(msg)            # every rsrl_msgs/Action
    writer.write_episode_summary(msg)   # every rsrl_msgs/EpisodeSummary
    writer.write_risk_report(msg)       # every rsrl_msgs/RiskReport it publishes
    writer.close()                      # on shutdown: writes the MCAP summary + footer

``msg`` may be an rclpy message object, any object with the message's attributes, or a plain
dict (numpy arrays and array.array are converted). Pass ``topic=`` with the *resolved* topic
name the node subscribed to (``subscription.topic_name``) if it differs from the default, and
``log_time_ns=`` for the receive time (default: now). The publish time is taken from
``header.stamp`` (or the log time when the stamp is zero).

Durability
----------
Messages are written in zstd-compressed chunks. When an episode finishes (an EnvStep with any
``terminated``/``truncated`` flag, and again when its EpisodeSummary arrives) the writer closes
the open chunk, flushes the file and fsyncs it (``end_episode()``; callable by hand too). So a
SIGKILL or power loss loses at most the episodes still in progress; the file then has no
summary/footer and is read with :func:`rsrl_eval_node.bag_reader.read_bag` (or mcap's
non-seeking reader), which stops at the last complete record and reports the truncation.
``fsync_interval`` > 0 rate-limits the fsync (the flush to the OS, which is all a process kill
needs, still happens at every episode end).

``end_episode`` is mcap's public ``Writer.flush()`` (it finishes the chunk in progress and
flushes the stream) plus the fsync.

What crossed the wire: the evaluator node records the CDR bytes it received with
:meth:`BagWriter.write_cdr` (a channel per topic, the schema named by the message type), so the
bag holds exactly what the publishers sent; the ``write_*`` methods that take message objects or
dicts encode them (for tests, tools and the RiskReport the evaluator publishes itself).

Memory: the MCAP writer keeps the index of every chunk until ``finish()`` writes the summary
(~1.2 KB of ChunkIndex objects per episode with two chunks per episode); a split recording
(:class:`SplitBagWriter`, the evaluator's ``max_bag_episodes``) bounds it.
"""
from __future__ import annotations

import array
import datetime as _dt
import importlib
import math
import os
import threading
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
from mcap.records import Schema
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from mcap_ros2._dynamic import serialize_dynamic

from rsrl_common.cdr import MessageCodec
from rsrl_common.env_spec import ENV_SPECS

from . import ros2_schemas as schemas

PathLike = Union[str, os.PathLike]

BAG_FORMAT_VERSION = "1"
LIBRARY = "rsrl_eval_node.bag_writer"
RSRL_METADATA_NAME = "rsrl"
RUN_METADATA_NAME = "rsrl_run"  # one metadata record per run of the env node in the bag
INCOMPLETE_METADATA_NAME = "rsrl_incomplete_episode"  # one per episode the bag does not hold whole

DEFAULT_TOPICS: Dict[str, str] = {
    "env_step": "/env_step",
    "action": "/action",
    "episode_summary": "/episode_summary",
    "risk_report": "/risk_report",
    "agent_metrics": "/agent_metrics",
}
# One sensor_msgs/JointState topic per environment ({env_id} is filled in).
DEFAULT_STATE_TOPIC = "/env_state/env_{env_id}"

_KIND_SCHEMA = {
    "env_step": schemas.ENV_STEP,
    "action": schemas.ACTION,
    "episode_summary": schemas.EPISODE_SUMMARY,
    "risk_report": schemas.RISK_REPORT,
    "agent_metrics": schemas.AGENT_METRICS,
    "state": schemas.JOINT_STATE,
}



class CodecEncoder:
    """A recorded type's CDR encoder from rsrl_common.cdr, where mcap_ros2's dynamic one is the
    fallback: the same bytes (tests/test_bag.py checks it), several times faster, so that the
    recorder keeps up with the lockstep loop. A message without some field (a plain dict may
    leave fields out) goes to the dynamic encoder, which fills in the defaults."""

    def __init__(self, codec: MessageCodec, fallback: Callable[[Any], bytes]):
        self.codec, self.fallback = codec, fallback

    def __call__(self, plain: Mapping) -> bytes:
        flat: Dict[str, Any] = {}
        _flatten(plain, "", flat)
        if len(flat) != len(self.codec.fields):
            return self.fallback(plain)
        try:
            return self.codec.encode(flat)
        except KeyError:
            return self.fallback(plain)

    @classmethod
    def for_schema(cls, schema_name: str, fallback: Callable[[Any], bytes]) -> Callable[[Any], bytes]:
        """CodecEncoder if the type's Python message class is importable (rosidl, no rclpy) and
        the codec reads all its field types; else the fallback itself."""
        package, _, name = schema_name.split("/")
        try:
            codec = MessageCodec(getattr(importlib.import_module(f"{package}.msg"), name))
        except (ImportError, AttributeError, TypeError):
            return fallback
        return cls(codec, fallback)


def _flatten(plain: Mapping, prefix: str, out: Dict[str, Any]) -> None:
    """{"header": {"stamp": {"sec": 1}}} -> out["header.stamp.sec"] = 1 (the codec's field names)."""
    for key, value in plain.items():
        if isinstance(value, Mapping):
            _flatten(value, f"{prefix}{key}.", out)
        else:
            out[prefix + key] = value


# rmw's "infinite" duration (RMW_DURATION_INFINITE) as rosbag2 serialises it.
_INFINITE = (9223372036, 854775807)


def qos_profile_yaml(
    reliability: str = "reliable",
    durability: str = "volatile",
    history: str = "keep_last",
    depth: int = 10,
) -> str:
    """One offered QoS profile in the YAML rosbag2 (Jazzy, metadata version >= 9) writes.

    rosbag2 stores a YAML *list* of the profiles offered by the topic's publishers under the
    channel metadata key ``offered_qos_profiles``; policies are strings (``reliable``,
    ``best_effort``, ``volatile``, ``transient_local``, ``keep_last``, ``keep_all``), durations
    are {sec, nsec} with rmw's infinite value for "unset".
    """
    for value, allowed in (
        (reliability, ("reliable", "best_effort", "system_default")),
        (durability, ("volatile", "transient_local", "system_default")),
        (history, ("keep_last", "keep_all", "system_default")),
    ):
        if value not in allowed:
            raise ValueError(f"QoS policy {value!r} is not one of {allowed}")
    inf = f"\n    sec: {_INFINITE[0]}\n    nsec: {_INFINITE[1]}"
    return (
        f"- history: {history}\n"
        f"  depth: {int(depth)}\n"
        f"  reliability: {reliability}\n"
        f"  durability: {durability}\n"
        f"  deadline:{inf}\n"
        f"  lifespan:{inf}\n"
        f"  liveliness: automatic\n"
        f"  liveliness_lease_duration:{inf}\n"
        f"  avoid_ros_namespace_conventions: false"
    )


DEFAULT_QOS = qos_profile_yaml()


class BagExistsError(FileExistsError):
    """The bag file already exists; a new run never overwrites an old bag."""


# ----------------------------------------------------------------------------- helpers
def fresh_bag_path(
    directory: PathLike = "bags",
    prefix: str = "rsrl",
    now: Optional[_dt.datetime] = None,
    suffix: str = ".mcap",
) -> Path:
    """``<directory>/<prefix>_YYYYmmdd-HHMMSS_ffffff.mcap``, with ``_1``, ``_2``... if taken.

    Creates ``directory``. The name is only a proposal: :class:`BagWriter` opens it with
    exclusive creation, so two processes racing for one name cannot both get it
    (:meth:`BagWriter.create_fresh` retries).
    """
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    stamp = (now or _dt.datetime.now()).strftime("%Y%m%d-%H%M%S_%f")
    base = f"{prefix}_{stamp}"
    candidate = d / f"{base}{suffix}"
    i = 0
    while candidate.exists():
        i += 1
        candidate = d / f"{base}_{i}{suffix}"
    return candidate


_PLAIN_SCALARS = frozenset((type(None), bool, int, float, str))


def to_plain(obj: Any) -> Any:
    """A message (rclpy object, mcap_ros2 decoded object, namespace or dict) as dicts/lists.

    numpy arrays/scalars and array.array become lists/Python numbers (mcap_ros2's encoder
    rejects numpy arrays).
    """
    kind = type(obj)   # the types of a received message's fields first: the recorder calls this per message
    if kind in _PLAIN_SCALARS:
        return obj
    if kind is array.array or kind is np.ndarray:
        return obj.tolist()
    if kind is list and all(type(v) in _PLAIN_SCALARS for v in obj):
        return list(obj)
    if obj is None or isinstance(obj, bool | int | float | str):
        return obj
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, array.array):
        return obj.tolist()
    if isinstance(obj, bytes | bytearray | memoryview):
        return list(bytes(obj))
    if isinstance(obj, Mapping):
        return {str(k): to_plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_plain(v) for v in obj]
    get_fields = getattr(obj, "get_fields_and_field_types", None)
    if callable(get_fields):  # rclpy generated message
        return {name: to_plain(getattr(obj, name)) for name in get_fields()}
    slots = getattr(type(obj), "__slots__", None)
    if slots:  # mcap_ros2 decoded messages
        names = [slots] if isinstance(slots, str) else list(slots)
        return {n: to_plain(getattr(obj, n)) for n in names if not n.startswith("_")}
    if hasattr(obj, "__dict__"):
        return {k: to_plain(v) for k, v in vars(obj).items() if not k.startswith("_")}
    raise TypeError(f"cannot convert {type(obj).__name__} to a message dict")


def stamp_ns(msg: Mapping) -> int:
    """header.stamp of a plain message in ns (0 when absent)."""
    header = msg.get("header") or {}
    stamp = header.get("stamp") or {}
    return int(stamp.get("sec", 0) or 0) * 1_000_000_000 + int(stamp.get("nanosec", 0) or 0)


def env_kind(frame_id: str, observation_size: int) -> Optional[str]:
    """'CartPole' or 'Acrobot' from EnvStep.header.frame_id, else from the observation size."""
    f = (frame_id or "").lower()
    if f.startswith("cartpole"):
        return "CartPole"
    if f.startswith("acrobot"):
        return "Acrobot"
    if not f:
        return {4: "CartPole", 6: "Acrobot"}.get(int(observation_size))
    return None


def joint_states_from_env_step(step: Mapping,
                               applied_action: Optional[Callable[[int, int, int], Optional[int]]] = None,
                               ) -> List[Tuple[int, Dict[str, Any]]]:
    """(env_id, sensor_msgs/JointState dict) for each environment of a plain EnvStep.

    CartPole: joints ``cart`` (position [m], velocity [m/s], force [N]) and ``pole`` (angle [rad],
    angular velocity [rad/s], effort 0). Acrobot: ``joint1``/``joint2`` angles atan2(sin, cos),
    velocities, and torques [N m] (joint1 unactuated). ``effort`` is what drove the plant into this
    state: the action applied at the previous step, ``applied_action(env_id, episode, step - 1)``;
    0 at step 0 of an episode or when that action was not recorded. Unknown environments give no
    joint states.
    """
    env_ids = list(step.get("env_id") or [])
    dim = int(step.get("observation_size") or 0)
    obs = list(step.get("observation") or [])
    header = step.get("header") or {}
    kind = env_kind(header.get("frame_id", ""), dim)
    out: List[Tuple[int, Dict[str, Any]]] = []
    if kind is None or dim == 0:
        return out
    episodes, steps = list(step.get("episode") or []), list(step.get("step") or [])
    for i, env_id in enumerate(env_ids):
        row = obs[i * dim:(i + 1) * dim]
        action = None
        if applied_action is not None and i < len(steps) and steps[i] > 0:
            action = applied_action(int(env_id), int(episodes[i]), int(steps[i]) - 1)
        efforts = ENV_SPECS[kind].action_effort        # what the env applies (rsrl_common.env_spec)
        effort = efforts[action] if action is not None and 0 <= action < len(efforts) else (0.0, 0.0)
        if kind == "CartPole" and len(row) >= 4:
            names = list(ENV_SPECS[kind].joints)
            position = [float(row[0]), float(row[2])]
            velocity = [float(row[1]), float(row[3])]
        elif kind == "Acrobot" and len(row) >= 6:
            names = list(ENV_SPECS[kind].joints)
            position = [math.atan2(row[1], row[0]), math.atan2(row[3], row[2])]
            velocity = [float(row[4]), float(row[5])]
        else:
            continue
        out.append(
            (
                int(env_id),
                {
                    "header": {"stamp": dict(header.get("stamp") or {}), "frame_id": kind},
                    "name": names,
                    "position": position,
                    "velocity": velocity,
                    "effort": list(effort),
                },
            )
        )
    return out


def _check_env_step(step: Mapping) -> None:
    n = len(step.get("env_id") or [])
    for field in ("episode", "step", "reward", "terminated", "truncated", "pole_length"):
        got = len(step.get(field) or [])
        if got != n:
            raise ValueError(f"EnvStep.{field} has {got} entries for {n} environments")
    dim = int(step.get("observation_size") or 0)
    got = len(step.get("observation") or [])
    if got != n * dim:
        raise ValueError(
            f"EnvStep.observation has {got} values, expected {n} x observation_size {dim}"
        )


# ----------------------------------------------------------------------------- the writer
class BagWriter:
    """Writes rsrl messages to a new MCAP file; see the module docstring for the protocol.

    :param path: the .mcap file to create; an existing file raises :class:`BagExistsError`.
    :param topics: topic per kind (keys of DEFAULT_TOPICS) overriding the defaults.
    :param state_topic: JointState topic pattern with ``{env_id}``; None disables JointState.
    :param search_path: where the .msg files are (see ros2_schemas); default search path if None.
    :param qos_profiles: offered_qos_profiles YAML per kind ("state" for JointState), else
        DEFAULT_QOS (reliable, volatile, keep_last 10).
    :param metadata: extra str->str pairs stored in the file's ``rsrl`` metadata record.
    :param flush_on_episode_end: call :meth:`end_episode` automatically (see module docstring).
    :param fsync_interval: minimum seconds between fsyncs at episode ends (0: every time).
    """

    def __init__(
        self,
        path: PathLike,
        *,
        topics: Optional[Mapping[str, str]] = None,
        state_topic: Optional[str] = DEFAULT_STATE_TOPIC,
        search_path: Optional[Sequence[PathLike]] = None,
        qos_profiles: Optional[Mapping[str, str]] = None,
        metadata: Optional[Mapping[str, str]] = None,
        chunk_size: int = 1024 * 1024,
        compression: str = "zstd",
        flush_on_episode_end: bool = True,
        fsync_interval: float = 0.0,
    ):
        unknown = set(topics or {}) - set(DEFAULT_TOPICS)
        if unknown:
            raise ValueError(f"unknown topic kinds {sorted(unknown)}; use {sorted(DEFAULT_TOPICS)}")
        self.topics: Dict[str, str] = {**DEFAULT_TOPICS, **(topics or {})}
        self.state_topic = state_topic
        self._first_action: Dict[int, Dict[Tuple[int, int], int]] = {}
        self.flush_on_episode_end = bool(flush_on_episode_end)
        self.fsync_interval = float(fsync_interval)
        self._qos = dict(qos_profiles or {})
        self._schema_texts = schemas.all_schemas(search_path)  # fail before creating the file
        self._search_path = search_path
        try:
            comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                    "none": CompressionType.NONE, "": CompressionType.NONE}[compression]
        except KeyError:
            raise ValueError(f"compression must be 'zstd', 'lz4' or 'none', got {compression!r}") from None

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._file = open(self.path, "xb")  # exclusive: never overwrite
        except FileExistsError:
            raise BagExistsError(
                f"refusing to overwrite existing bag {str(self.path)!r}; a new run needs a new "
                "file (use BagWriter.create_fresh(directory) or fresh_bag_path())"
            ) from None
        try:
            self._mcap = McapWriter(self._file, chunk_size=chunk_size, compression=comp,
                                    enable_crcs=True)
            import mcap_ros2  # noqa: F401  (version for the library string)

            self._mcap.start(
                profile="ros2",
                library=f"{LIBRARY}/{BAG_FORMAT_VERSION} mcap-ros2-support/"
                        f"{getattr(mcap_ros2, '__version__', '?')}",
            )
            info = {
                "bag_format_version": BAG_FORMAT_VERSION,
                "writer": LIBRARY,
                "created": _dt.datetime.now(_dt.UTC).isoformat(),
            }
            info.update({str(k): str(v) for k, v in (metadata or {}).items()})
            # Outside any chunk, so even a bag killed before its first episode ends is
            # recognisable as an rsrl bag.
            self._mcap.add_metadata(RSRL_METADATA_NAME, info)
            self._file.flush()
        except BaseException:
            self._file.close()
            raise

        self._lock = threading.RLock()
        self._schemas: Dict[str, Schema] = {}
        self._encoders: Dict[str, Any] = {}
        self._channels: Dict[str, Tuple[int, str]] = {}  # topic -> (channel id, schema name)
        self._sequence: Dict[int, int] = {}
        self._last_fsync = 0.0
        self._closed = False
        self.message_count = 0
        self.episodes_ended = 0

    # ------------------------------------------------------------------ construction helpers
    @classmethod
    def create_fresh(cls, directory: PathLike = "bags", prefix: str = "rsrl", **kwargs: Any) -> BagWriter:
        """A writer on a new timestamped file in ``directory`` (see :func:`fresh_bag_path`)."""
        for _ in range(100):
            try:
                return cls(fresh_bag_path(directory, prefix), **kwargs)
            except BagExistsError:
                continue
        raise BagExistsError(f"could not find a free bag name in {directory!s}")

    # ------------------------------------------------------------------ public API
    @property
    def closed(self) -> bool:
        return self._closed

    def write_run(self, run_id: int, started_ns: int, **info: Any) -> None:
        """Note a run of the env node (rsrl_common.run_id) in a ``rsrl_run`` metadata record.

        Called when the first step of a run is recorded: the bag then lists every run it holds
        (run id as 16 hex digits and as a decimal, start time in ns and ISO 8601, ``info``).
        """
        started = _dt.datetime.fromtimestamp(int(started_ns) / 1e9, _dt.UTC)
        record = {"run_id": str(int(run_id)), "run_id_hex": f"{int(run_id):016x}",
                  "started_ns": str(int(started_ns)), "started": started.isoformat()}
        record.update({str(k): str(v) for k, v in info.items()})
        with self._lock:
            self._check_open()
            self._mcap.add_metadata(RUN_METADATA_NAME, record)

    def write_incomplete_episode(self, run_id: int, env_id: int, episode: int, missing: str,
                                 **info: Any) -> None:
        """List an episode the bag does not hold whole in a ``rsrl_incomplete_episode`` metadata
        record: its key, what is missing (e.g. "steps 12-200, actions 11-199, summary"), and
        ``info`` (the summary's fields when there is one: it is not written as a message)."""
        record = {"run_id": str(int(run_id)), "env_id": str(int(env_id)), "episode": str(int(episode)),
                  "missing": str(missing)}
        record.update({str(k): str(v) for k, v in info.items()})
        with self._lock:
            self._check_open()
            self._mcap.add_metadata(INCOMPLETE_METADATA_NAME, record)

    def write_cdr(self, topic: str, schema_name: str, data: bytes, log_time_ns: Optional[int] = None,
                  publish_time_ns: Optional[int] = None) -> None:
        """Record a message as the CDR bytes that arrived (a raw subscription), on channel
        ``topic`` with schema ``schema_name`` (pkg/msg/Type; any type whose .msg is on the
        search path). publish_time_ns: the message's header stamp if known, else the log time."""
        with self._lock:
            self._check_open()
            t = self._now(log_time_ns)
            cid = self._channel_of(schema_name, topic, self._qos.get(topic, DEFAULT_QOS))
            self._sequence[cid] += 1
            self._mcap.add_message(channel_id=cid, log_time=t, data=bytes(data),
                                   publish_time=publish_time_ns or t, sequence=self._sequence[cid])
            self.message_count += 1

    def write_env_step(self, msg: Any, log_time_ns: Optional[int] = None,
                       topic: Optional[str] = None) -> List[Tuple[int, int]]:
        """Record one EnvStep (and a JointState per environment).

        Returns the (env_id, episode) pairs whose episode ended with this step; when any did and
        ``flush_on_episode_end`` is set, :meth:`end_episode` has been called.
        """
        step = to_plain(msg)
        _check_env_step(step)
        with self._lock:
            t = self._now(log_time_ns)
            self._write("env_step", topic or self.topics["env_step"], step, t)
            if self.state_topic:
                for env_id, js in joint_states_from_env_step(step, self._applied_action):
                    self._write("state", self.state_topic.format(env_id=env_id), js, t)
            ended = [
                (int(e), int(ep))
                for e, ep, term, trunc in zip(step["env_id"], step["episode"],
                                              step["terminated"], step["truncated"])
                if term or trunc
            ]
            if ended:
                self.episodes_ended += len(ended)
                if self.flush_on_episode_end:
                    self.end_episode()
            return ended

    def write_action(self, msg: Any, log_time_ns: Optional[int] = None,
                     topic: Optional[str] = None) -> None:
        """Record one Action (and remember it as the effort of the JointState that follows)."""
        action = to_plain(msg)
        with self._lock:
            self._write("action", topic or self.topics["action"], action, self._now(log_time_ns))
            for env_id, episode, step, a in zip(action.get("env_id") or [], action.get("episode") or [],
                                                action.get("step") or [], action.get("action") or []):
                # the env applies the first valid answer; duplicates and stale ones change nothing
                self._first_action.setdefault(int(env_id), {}).setdefault((int(episode), int(step)), int(a))

    def _applied_action(self, env_id: int, episode: int, step: int) -> Optional[int]:
        """The action recorded for (episode, step) of env_id; forgets everything older."""
        answers = self._first_action.get(env_id)
        if not answers:
            return None
        action = answers.get((episode, step))
        for key in [k for k in answers if k < (episode, step)]:
            del answers[key]
        return action

    def write_episode_summary(self, msg: Any, log_time_ns: Optional[int] = None,
                              topic: Optional[str] = None) -> None:
        """Record one EpisodeSummary; ends the episode on disk (chunk + flush + fsync)."""
        with self._lock:
            self._write("episode_summary", topic or self.topics["episode_summary"],
                        to_plain(msg), self._now(log_time_ns))
            if self.flush_on_episode_end:
                self.end_episode()

    def write_risk_report(self, msg: Any, log_time_ns: Optional[int] = None,
                          topic: Optional[str] = None) -> None:
        """Record one RiskReport and flush it to disk."""
        with self._lock:
            self._write("risk_report", topic or self.topics["risk_report"], to_plain(msg),
                        self._now(log_time_ns))
            self.end_episode()

    def write_agent_metrics(self, msg: Any, log_time_ns: Optional[int] = None,
                            topic: Optional[str] = None) -> None:
        """Record one AgentMetrics (on disk with the next episode's flush)."""
        with self._lock:
            self._write("agent_metrics", topic or self.topics["agent_metrics"], to_plain(msg),
                        self._now(log_time_ns))

    def end_episode(self, fsync: Optional[bool] = None) -> None:
        """Close the open chunk, flush the file and (rate-limited) fsync it.

        Everything written so far is then in complete records on disk. ``fsync=True/False``
        overrides the rate limit.
        """
        with self._lock:
            self._check_open()
            self._mcap.flush()   # finishes the open chunk, writes it and flushes the file
            now = time.monotonic()
            if fsync is None:
                fsync = now - self._last_fsync >= self.fsync_interval
            if fsync:
                os.fsync(self._file.fileno())
                self._last_fsync = now

    flush = end_episode

    def close(self) -> None:
        """Write the MCAP summary and footer, fsync and close. Idempotent."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                self._mcap.finish()
                self._file.flush()
                os.fsync(self._file.fileno())
            finally:
                self._file.close()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # ------------------------------------------------------------------ internals
    @staticmethod
    def _now(log_time_ns: Optional[int]) -> int:
        return time.time_ns() if log_time_ns is None else int(log_time_ns)

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError(f"bag {str(self.path)!r} is closed")

    def _schema(self, name: str) -> Schema:
        s = self._schemas.get(name)
        if s is None:
            text = self._schema_texts.get(name) or schemas.build_schema_text(name, self._search_path)
            data = text.encode()
            sid = self._mcap.register_schema(name, SchemaEncoding.ROS2, data)
            s = Schema(id=sid, name=name, encoding=SchemaEncoding.ROS2, data=data)
            enc = serialize_dynamic(name, text)
            if name not in enc:
                raise RuntimeError(f"mcap_ros2 could not parse the schema of {name}")
            self._schemas[name] = s
            self._encoders[name] = CodecEncoder.for_schema(name, enc[name])
        return s

    def _channel(self, kind: str, topic: str) -> int:
        return self._channel_of(_KIND_SCHEMA[kind], topic, self._qos.get(kind, DEFAULT_QOS))

    def _channel_of(self, schema_name: str, topic: str, qos: str) -> int:
        entry = self._channels.get(topic)
        if entry is None:
            schema = self._schema(schema_name)
            cid = self._mcap.register_channel(
                topic=topic,
                message_encoding=MessageEncoding.CDR,
                schema_id=schema.id,
                metadata={"offered_qos_profiles": qos},
            )
            self._channels[topic] = (cid, schema_name)
            self._sequence[cid] = 0
            return cid
        cid, existing = entry
        if existing != schema_name:
            raise ValueError(f"topic {topic!r} already carries {existing}, not {schema_name}")
        return cid

    def _write(self, kind: str, topic: str, msg: Mapping, log_time: int) -> None:
        self._check_open()
        cid = self._channel(kind, topic)
        data = self._encoders[_KIND_SCHEMA[kind]](msg)
        publish = stamp_ns(msg) or log_time
        self._sequence[cid] += 1
        self._mcap.add_message(channel_id=cid, log_time=log_time, data=data,
                               publish_time=publish, sequence=self._sequence[cid])
        self.message_count += 1


# ----------------------------------------------------------------------------- split recordings
PART_INFIX = ".part-"  # <stem>.mcap, then <stem>.part-2.mcap, <stem>.part-3.mcap, ...


def part_path(first: PathLike, number: int) -> Path:
    """Part ``number`` (1-based) of the recording whose first file is ``first``."""
    first = Path(first)
    return first if number == 1 else first.with_name(f"{first.stem}{PART_INFIX}{number}{first.suffix}")


def split_set_files(first: PathLike) -> List[Path]:
    """The files of a split recording, in order: ``first`` and its existing parts 2, 3, ..."""
    files = [Path(first)]
    while part_path(first, len(files) + 1).exists():
        files.append(part_path(first, len(files) + 1))
    return files


class SplitBagWriter:
    """A recording split into several MCAP files, as rosbag2's --max-bag-size does.

    An MCAP writer keeps the index of every chunk it wrote (for the summary at the end), so its
    memory grows with the recording (~1.2 KB per episode). After
    ``max_episodes`` episode summaries or ``max_bytes`` bytes (0: no limit) the current file is
    finished (summary, footer) and the next part is started, so memory stays bounded. Parts are
    named ``<first stem>.part-<n>.mcap`` and carry metadata ``part``/``first_part``; each part
    repeats the ``rsrl_run`` records of the runs seen so far, so every file is readable alone.
    :func:`rsrl_eval_node.bag_reader.read_bag` reads the whole set as one recording. The split
    happens after a summary is written (an episode boundary); an episode in progress then has its
    first steps in one part and the rest in the next, and the reader joins them by key.

    ``path`` is the first part's path: the name of the recording (the reports go beside it).
    """

    def __init__(self, first: BagWriter, *, max_episodes: int = 0, max_bytes: int = 0,
                 **writer_kwargs: Any):
        if max_episodes < 0 or max_bytes < 0:
            raise ValueError("max_episodes and max_bytes must be >= 0 (0: no limit)")
        self.current = first
        self.path = first.path
        self.parts: List[Path] = [first.path]
        self.max_episodes, self.max_bytes = int(max_episodes), int(max_bytes)
        self._kwargs = writer_kwargs
        self._runs: List[Tuple[int, int, Dict[str, Any]]] = []
        self._summaries_in_part = 0
        self._closed_messages = 0

    @classmethod
    def create_fresh(cls, directory: PathLike = "bags", prefix: str = "rsrl", *, max_episodes: int = 0,
                     max_bytes: int = 0, **writer_kwargs: Any) -> SplitBagWriter:
        first = BagWriter.create_fresh(directory, prefix, **writer_kwargs)
        return cls(first, max_episodes=max_episodes, max_bytes=max_bytes, **writer_kwargs)

    @property
    def closed(self) -> bool:
        return self.current.closed

    @property
    def message_count(self) -> int:
        return self._closed_messages + self.current.message_count

    def write_run(self, run_id: int, started_ns: int, **info: Any) -> None:
        self._runs.append((int(run_id), int(started_ns), dict(info)))
        self.current.write_run(run_id, started_ns, **info)

    def write_env_step(self, msg: Any, **kwargs: Any):
        return self.current.write_env_step(msg, **kwargs)

    def write_action(self, msg: Any, **kwargs: Any) -> None:
        self.current.write_action(msg, **kwargs)

    def write_risk_report(self, msg: Any, **kwargs: Any) -> None:
        self.current.write_risk_report(msg, **kwargs)

    def write_agent_metrics(self, msg: Any, **kwargs: Any) -> None:
        self.current.write_agent_metrics(msg, **kwargs)

    def write_cdr(self, topic: str, schema_name: str, data: bytes, **kwargs: Any) -> None:
        self.current.write_cdr(topic, schema_name, data, **kwargs)

    def write_incomplete_episode(self, run_id: int, env_id: int, episode: int, missing: str, **info: Any) -> None:
        self.current.write_incomplete_episode(run_id, env_id, episode, missing, **info)

    def end_episode(self, fsync: Optional[bool] = None) -> None:
        self.current.end_episode(fsync)

    def end_summary(self) -> None:
        """After an EpisodeSummary was recorded with write_cdr: flush, count it, split if due."""
        self.current.end_episode()
        self._summaries_in_part += 1
        if self._split_due():
            self._next_part()

    def write_episode_summary(self, msg: Any, **kwargs: Any) -> None:
        self.current.write_episode_summary(msg, **kwargs)
        self._summaries_in_part += 1
        if self._split_due():
            self._next_part()

    def close(self) -> None:
        self.current.close()

    def _split_due(self) -> bool:
        if self.max_episodes and self._summaries_in_part >= self.max_episodes:
            return True
        return bool(self.max_bytes) and self.current.path.stat().st_size >= self.max_bytes

    def _next_part(self) -> None:
        number = len(self.parts) + 1
        metadata = dict(self._kwargs.get("metadata") or {})
        metadata.update(part=str(number), first_part=self.path.name)
        successor = BagWriter(part_path(self.path, number), **{**self._kwargs, "metadata": metadata})
        for run_id, started_ns, info in self._runs:
            successor.write_run(run_id, started_ns, **info)
        self._closed_messages += self.current.message_count
        self.current.close()
        self.current = successor
        self.parts.append(successor.path)
        self._summaries_in_part = 0
