"""Recorder: what the evaluator writes to its MCAP bag, from the raw CDR bytes it receives. No rclpy.

Reads the keys and flags it needs with rsrl_common.cdr, drops duplicates and counts gaps
(stream_keys), holds a summary back until its episode is in the bag, ends episodes in the
bag_writer, and lists at the stop what the bag does not hold whole.
"""
from __future__ import annotations

from typing import Callable, NamedTuple, Optional

import numpy as np
from sensor_msgs.msg import JointState

from rsrl_common.cdr import CdrError, MessageCodec
from rsrl_common.run_id import run_id_text
from rsrl_common.topics import ACTION, AGENT_METRICS, ENV_STEP, EPISODE_SUMMARY, JOINT_STATES
from rsrl_eval_node.bag_writer import SplitBagWriter
from rsrl_eval_node.stream_keys import EpisodeKey, HeldSummaries, KeyTracker, missing_parts
from rsrl_msgs.msg import Action, AgentMetrics, EnvStep, EpisodeSummary

ENV_STEP_ARRAYS = ("env_id", "episode", "step", "reward", "terminated", "truncated", "episode_seed",
                   "pole_length")
ACTION_ARRAYS = ("env_id", "episode", "step", "action")


class RecordedTopic(NamedTuple):
    topic: str             # relative name (resolved in the node's namespace)
    msg_type: type         # the message class (its pkg/msg/Type names the bag's schema)
    reader: Optional[str]  # the Recorder method that reads the message first; None: recorded as it came


# What the bag records, one line per topic. Every one is taken as raw CDR bytes and those bytes
# are written; a reader method looks into the fields it needs (keys, flags, a summary's numbers).
RECORDED_TOPICS = (
    RecordedTopic(ENV_STEP, EnvStep, "on_env_step"),
    RecordedTopic(ACTION, Action, "on_action"),
    RecordedTopic(EPISODE_SUMMARY, EpisodeSummary, "on_episode"),
    RecordedTopic(JOINT_STATES, JointState, None),
    RecordedTopic(AGENT_METRICS, AgentMetrics, None),   # the agent's training metrics (metrics_every)
)


def schema_name(msg_type: type) -> str:
    """pkg/msg/Type of a generated message class (what rosbag2 and Rerun match on)."""
    return f"{msg_type.__module__.split('.')[0]}/msg/{msg_type.__name__}"


def stamp_of(fields: dict) -> int:
    """header.stamp of decoded fields in ns (0 when the message has none)."""
    return int(fields.get("header.stamp.sec", 0)) * 1_000_000_000 + int(fields.get("header.stamp.nanosec", 0))


def episode_key(msg: dict) -> EpisodeKey:
    return EpisodeKey(int(msg["run_id"]), int(msg["env_id"]), int(msg["episode"]))


def subset_entries(fields: dict, keep: list[int], per_env_fields, observation_size: int = 0,
                   row_fields: tuple = ()) -> dict:
    """Decoded fields with only the entries `keep` of their per-env arrays (to re-encode the
    fresh entries of a message some of whose entries were duplicates: rare, num_envs > 1).

    observation (with observation_size) and the row_fields (row-major [entries x k] arrays such
    as EnvStep.parameter_values, Action.action_values; empty ones stay empty) keep their rows `keep`."""
    out = dict(fields)
    for name in per_env_fields:
        out[name] = np.asarray(fields[name])[keep]
    if observation_size:
        out["observation"] = np.asarray(fields["observation"]).reshape(-1, observation_size)[keep].reshape(-1)
    entries = len(np.asarray(fields[per_env_fields[0]]))
    for name in row_fields:
        values = np.asarray(fields[name])
        if values.size and entries:
            out[name] = values.reshape(entries, -1)[keep].reshape(-1)
    return out


class Recorder:
    """Writes the recorded topics to a bag; on_summary(fields, key) gets every EpisodeSummary
    once it is recorded or held. `channels` maps each relative topic of RECORDED_TOPICS to its
    (resolved name, schema); open() makes the bag."""

    def __init__(self, log, on_summary: Callable[[dict, EpisodeKey], None] = lambda fields, key: None):
        self.log = log
        self.on_summary = on_summary
        self.bag: SplitBagWriter | None = None
        self.channels: dict[str, tuple[str, str]] = {}   # relative topic -> (resolved name, schema)
        self.step_keys, self.action_keys = KeyTracker(), KeyTracker()
        # summaries held back until their episode's last step is recorded (see on_episode)
        self.pending_summaries: HeldSummaries[tuple] = HeldSummaries()
        self.ended: dict[tuple[int, int], bool] = {}   # (run, env) -> its last recorded step ended an episode
        self.malformed = 0
        self.messages_received = 0
        self.env_kind = ""            # header.frame_id of the env's step messages, once seen
        self._first_step_logged = False
        self.step_codec, self.action_codec = MessageCodec(EnvStep), MessageCodec(Action)
        self.summary_codec = MessageCodec(EpisodeSummary)

    def open(self, bag_dir, *, max_episodes: int, max_bytes: int, risk_report_topic: str,
             metadata: dict) -> SplitBagWriter:
        """A new bag in bag_dir (OSError if it cannot be made)."""
        self.bag = SplitBagWriter.create_fresh(
            bag_dir, max_episodes=max_episodes, max_bytes=max_bytes,
            topics={"env_step": self.channels[ENV_STEP][0], "action": self.channels[ACTION][0],
                    "episode_summary": self.channels[EPISODE_SUMMARY][0],
                    "risk_report": risk_report_topic},
            state_topic=None,   # the env node publishes joint_states itself: recorded as it came
            metadata=metadata)
        return self.bag

    def stream_counts(self) -> dict:
        """The recording's numbers for the report."""
        return {"runs": [run_id_text(r) for r in self.step_keys.runs],
                "duplicate_steps_dropped": self.step_keys.dropped,
                "duplicate_actions_dropped": self.action_keys.dropped,
                "env_steps_missed": self.step_keys.missed}

    # --- the topics ---------------------------------------------------------------------------
    def _record(self, topic: str, data: bytes, stamp_ns: int = 0) -> None:
        name, schema = self.channels[topic]
        self.bag.write_cdr(name, schema, data, publish_time_ns=stamp_ns or None)

    def recorder_of(self, topic: str) -> Callable[[bytes], None]:
        """The callback of a topic recorded as it came (no reader)."""
        def record(data: bytes) -> None:
            self.messages_received += 1
            if not self.bag.closed:
                self._record(topic, data)
        return record

    def on_env_step(self, data: bytes) -> None:
        """An EnvStep as the CDR bytes that arrived: keys checked, the bytes recorded."""
        self.messages_received += 1
        try:
            msg = self.step_codec.decode(data)
        except CdrError as error:
            self._malformed("EnvStep", error)
            return
        n = len(msg["env_id"])
        if len(msg["episode_seed"]) == 0:   # written without the field (by hand): seeds 0
            msg["episode_seed"] = np.zeros(n, dtype=np.uint64)
        if any(len(msg[f]) != n for f in ENV_STEP_ARRAYS[1:]) or \
                len(msg["observation"]) != n * msg["observation_size"] or \
                len(msg["parameter_values"]) != n * len(msg["parameter_names"]):
            self._malformed("EnvStep", "per-environment arrays of different lengths")
            return
        run_id = int(msg["run_id"])
        missed, runs = self.step_keys.missed, len(self.step_keys.runs)
        keep = self.step_keys.fresh(run_id, msg["env_id"].tolist(), msg["episode"].tolist(), msg["step"].tolist())
        if len(self.step_keys.runs) > runs:
            self._new_run(msg)
        if self.step_keys.missed > missed:
            self.log.warning(
                f"{self.step_keys.missed} env steps never reached the recorder so far (it fell "
                "more than the publisher's queue depth behind; the bag has gaps)",
                throttle_duration_sec=5.0)
        self.env_kind = msg["header.frame_id"] or self.env_kind
        if not keep:
            return
        if not self._first_step_logged:
            self._first_step_logged = True
            self.log.info(
                f"first EnvStep recorded: {msg['header.frame_id']} x{n}, episode "
                f"{msg['episode'].tolist()} step {msg['step'].tolist()}")
        if len(keep) < n:   # some entries were duplicates: record the fresh ones only
            msg = subset_entries(msg, keep, ENV_STEP_ARRAYS, int(msg["observation_size"]),
                                 row_fields=("parameter_values",))
            data = self.step_codec.encode(msg)
        self._record(ENV_STEP, data, stamp_of(msg))
        ended = np.asarray(msg["terminated"]) | np.asarray(msg["truncated"])
        for env_id, done in zip(np.asarray(msg["env_id"]).tolist(), ended.tolist()):
            self.ended[(run_id, env_id)] = done
        if ended.any():
            self.bag.end_episode()
        self._write_released_summaries()

    def _write_released_summaries(self) -> None:
        for data, summary in self.pending_summaries.release(self.step_keys, self.action_keys):
            self._record_summary(data, summary)

    def _record_summary(self, data: bytes, summary: dict) -> None:
        self._record(EPISODE_SUMMARY, data, stamp_of(summary))
        self.bag.end_summary()

    def _new_run(self, msg: dict) -> None:
        """A run of the env node not seen before: note it in the bag's metadata and the log."""
        started = int(msg["run_started.sec"]) * 1_000_000_000 + int(msg["run_started.nanosec"])
        n = len(msg["env_id"])
        self.bag.write_run(int(msg["run_id"]), started, env_kind=msg["header.frame_id"], num_envs=n)
        self.log.info(
            f"recording run {run_id_text(int(msg['run_id']))} of the env node ({msg['header.frame_id']} "
            f"x{n}; run {len(self.step_keys.runs)} of this bag)")

    def on_action(self, data: bytes) -> None:
        """An Action as the CDR bytes that arrived: keys checked, the bytes recorded."""
        self.messages_received += 1
        try:
            msg = self.action_codec.decode(data)
        except CdrError as error:
            self._malformed("Action", error)
            return
        n = len(msg["env_id"])
        # discrete kinds: one `action` per entry; continuous kinds: `action` empty and
        # action_values [n x action size]
        continuous = len(msg["action"]) == 0 and n > 0 and len(msg["action_values"]) > 0
        if not (n == len(msg["episode"]) == len(msg["step"]) and (
                len(msg["action"]) == n if not continuous else len(msg["action_values"]) % n == 0)):
            self._malformed("Action", "arrays of different lengths")
            return
        keep = self.action_keys.fresh(int(msg["run_id"]), msg["env_id"].tolist(), msg["episode"].tolist(),
                                      msg["step"].tolist())
        if not keep:
            return
        if len(keep) < len(msg["env_id"]):
            per_env = ACTION_ARRAYS[:3] if continuous else ACTION_ARRAYS
            msg = subset_entries(msg, keep, per_env, row_fields=("action_values",))
            data = self.action_codec.encode(msg)
        self._record(ACTION, data, stamp_of(msg))
        if len(self.pending_summaries):
            self._write_released_summaries()

    def on_episode(self, data: bytes) -> None:
        """An EpisodeSummary: recorded once its episode is (else held), then on_summary."""
        self.messages_received += 1
        try:
            msg = self.summary_codec.decode(data)
        except CdrError as error:
            self._malformed("EpisodeSummary", error)
            return
        # A recorder can take a summary before the last steps of its episode or the answer to
        # the last one (one queue per topic); writing it only after them keeps a cut bag free of
        # summaries of episodes whose steps or actions are not in it (the write flushes to disk).
        key = episode_key(msg)
        length = int(msg["length"])
        if self.step_keys.episode_recorded(key, length) and self.action_keys.episode_recorded(key, length):
            self._record_summary(data, msg)
        else:
            self.pending_summaries.hold(key, length, (data, msg))
        self.on_summary(msg, key)

    def _malformed(self, what, error) -> None:
        self.malformed += 1
        self.log.warning(f"not recorded: malformed {what} ({error}); "
                         f"{self.malformed} so far", throttle_duration_sec=2.0)

    # --- the stop -----------------------------------------------------------------------------
    def list_incomplete(self) -> list[str]:
        """Every episode the bag does not hold whole, as a metadata record each: the summaries
        still held (their steps or actions never came: the summary is kept in the record, not
        written as a message) and the episodes cut off at the stop (no last step, no summary)."""
        lines = []
        held_keys = set()
        for _data, summary in self.pending_summaries.release_all():
            key = episode_key(summary)
            held_keys.add(key)
            missing = missing_parts(key, int(summary["length"]), self.step_keys, self.action_keys)
            self.bag.write_incomplete_episode(
                *key, missing=f"{missing}; its EpisodeSummary is kept here, not as a message",
                mode=summary["mode"], episode_return=summary["episode_return"], length=summary["length"],
                pole_length=summary["pole_length"])
            lines.append(f"run {run_id_text(key.run_id)} env {key.env_id} episode {key.episode} "
                         f"({summary['mode']}): {missing} missing")
        for (run_id, env_id), last in self.step_keys.last.items():
            key = EpisodeKey(run_id, env_id, last.episode)
            if self.ended.get((run_id, env_id), True) or key in held_keys:
                continue
            missing = f"steps after step {last.step}, summary (cut off at the stop)"
            self.bag.write_incomplete_episode(*key, missing=missing)
            lines.append(f"run {run_id_text(run_id)} env {env_id} episode {last.episode}: {missing}")
        return lines

    def write_risk_report(self, msg, topic: str) -> None:
        """A published RiskReport, while the bag is open."""
        if not self.bag.closed:
            self.bag.write_risk_report(msg, topic=topic)
