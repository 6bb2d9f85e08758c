"""eval_node: records a run to MCAP and reports risk metrics per pole length (thin rclpy adapter).

Subscribes the topics of RECORDED_TOPICS -- `env/step` (rsrl_msgs/EnvStep), `agent/action`
(rsrl_msgs/Action), `agent/episode` (rsrl_msgs/EpisodeSummary), `agent/metrics`
(rsrl_msgs/AgentMetrics) and the env node's `joint_states` (sensor_msgs/JointState) -- as raw
CDR bytes and records the bytes it received to a new MCAP file in `bag_dir` (bag_writer: never
overwrites; each finished episode is flushed to disk, so a SIGKILL loses at most the episodes in progress). It reads the fields it needs (keys, flags, the
summary's numbers) with rsrl_common.cdr; a topic added to the table is recorded as it came.
Episodes are keyed by (run_id, env_id, episode): the env node draws a new run id at each start
(its episode counters restart at 0), and each new run is noted in the bag's metadata. The env
node republishes an unanswered step (resend) and the agent answers it again: such duplicates are
left out of the bag and counted; steps that never arrived are counted as missed and warned about
(stream_keys holds that logic, without ROS). Ctrl-C (or exit_when_done) first records what is
still queued, until every episode it has a summary of is complete or `drain_timeout` ends; an
episode whose steps, actions or summary the bag lacks is listed as incomplete (a
`rsrl_incomplete_episode` metadata record and the closing log line: key and what is missing),
never written as if whole. Then it closes the bag with its summary and writes the final report.

Finished evaluation episodes (EpisodeSummary.mode == "eval") feed the risk metrics per pole
length (risk_metrics via report.py); training episodes are recorded only. The node publishes an
rsrl_msgs/RiskReport on `eval/risk_report` (at most every `report_period` seconds while eval
episodes arrive, and at the end of each sweep level). Files beside the bag: each sweep n gets
<bag>.sweep-<n>.json/.csv/.md with its counted episodes (written when it ends, or at shutdown
if it is still running); <bag>.json/.csv/.md is the cumulative table of every eval episode
(sweeps and episodes evaluated by hand alike), rewritten at the end of each sweep and on shutdown.

Sweep (`sweep_pole_lengths`, `sweep_episodes`, `sweep_seed`): for each length the node sets the
env node's `pole_length` through its parameter service (what `ros2 param set` does), checks the
answer, then resets the env through `env/reset` with the level's seed
(sweep_plan.level_seed(sweep_seed, level)) and counts the first `sweep_episodes` eval episodes
that start at that reset or later (sweep_plan.SweepPlan): the counted episodes are a function of
the seeds, the level and their index within it (docs/reproducibility.md). After the sweep (done,
failed or cancelled) the env's pole_length is set back to what it was before
(`restore_pole_length`). Start it with the Trigger service `eval/start_sweep` or
`sweep_autostart`; `exit_when_done` ends the node afterwards (exit code 1 if the sweep failed).
Once a sweep has started, the RiskReport topic shows the latest sweep's counted episodes;
before that, every eval episode grouped by whatever lengths the episodes carry.

Everything is asynchronous on one single-threaded executor: service calls return futures whose
done-callbacks continue the sweep; no callback waits.
"""
from __future__ import annotations

import math
import os
import time
from pathlib import Path
from typing import NamedTuple, Optional

import numpy as np
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from rsrl_common.cdr import CdrError, MessageCodec
from rsrl_common.env_spec import ENV_SPECS
from rsrl_common.graph_checks import expect_one_publisher
from rsrl_common.lifecycle import request_exit, run
from rsrl_common.parameters import (
    accept_integers_for_doubles,
    check_finite_in_range,
    declare,
    describe,
    start_up_value,
    validate_changes,
)
from rsrl_common.run_id import run_id_text
from rsrl_common.topics import (
    ACTION,
    AGENT_METRICS,
    ENV_STEP,
    EPISODE_SUMMARY,
    JOINT_STATES,
    RESET_SERVICE,
    RISK_REPORT,
)
from rsrl_eval_node import report as reports
from rsrl_eval_node.bag_writer import SplitBagWriter
from rsrl_eval_node.stream_keys import EpisodeKey, HeldSummaries, KeyTracker, missing_parts
from rsrl_eval_node.sweep_plan import LEVEL_DONE, NOT_COUNTED, SWEEP_DONE, ReturnTally, SweepPlan, check_sweep_lengths
from rsrl_msgs.msg import Action, AgentMetrics, EnvStep, EpisodeSummary, RiskReport, RiskRow
from rsrl_msgs.srv import Reset

START_SWEEP_SERVICE = "eval/start_sweep"
CANCEL_SWEEP_SERVICE = "eval/cancel_sweep"
MODES = ("train", "eval")
# The recorder is not in the lockstep loop, so it can fall behind it (a starved core, an fsync).
# Its queue is deeper than the writers' (topics.STREAM_PUBLISH_QOS, KEEP_LAST 5,000): what DDS
# has delivered waits here until the recorder gets the CPU (bench/bench_recording.py --hog).
RECORD_QOS = QoSProfile(depth=10_000, reliability=ReliabilityPolicy.RELIABLE,
                        history=HistoryPolicy.KEEP_LAST)
ENV_STEP_ARRAYS = ("env_id", "episode", "step", "reward", "terminated", "truncated", "episode_seed",
                   "pole_length")
ACTION_ARRAYS = ("env_id", "episode", "step", "action")


class RecordedTopic(NamedTuple):
    topic: str             # relative name (resolved in the node's namespace)
    msg_type: type         # the message class (its pkg/msg/Type names the bag's schema)
    reader: Optional[str]  # the EvalNode method that reads the message first; None: recorded as it came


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
DOUBLES = ("report_period", "env_timeout", "drain_timeout")
DOUBLE_ARRAYS = ("alphas", "sweep_pole_lengths")


def default_bag_dir() -> str:
    root = os.environ.get("RSRL_ROOT")
    return str(Path(root) / "bags") if root else "bags"


def check_alphas(values) -> str | None:
    if len(values) == 0:
        return "must hold at least one tail level"
    for a in values:
        if not (isinstance(a, float) and math.isfinite(a) and 0.0 < a <= 1.0):
            return f"must hold levels in (0, 1], got {a!r}"
    return None


def check_node_name(value) -> str | None:
    name = str(value).strip("/")
    if not name or any(not (c.isalnum() or c in "_/") for c in name) or name[0].isdigit():
        return f"must be a node name such as rsrl_env or /run1/rsrl_env, got {value!r}"
    return None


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


class EvalNode(Node):
    def __init__(self, **kwargs):
        super().__init__("rsrl_eval", **kwargs)
        self._declare_parameters()
        self.follow_tally = ReturnTally()   # every eval episode (the report without a sweep)
        self.sweep: SweepPlan | None = None
        self.sweeps: list[SweepPlan] = []   # every sweep started, in order (sweep n = sweeps[n-1])
        self.algorithm, self.beta = "", 0.0
        self.episodes_seen = {mode: 0 for mode in MODES}
        self.step_keys, self.action_keys = KeyTracker(), KeyTracker()
        # summaries held back until their episode's last step is recorded (see on_episode)
        self.pending_summaries: HeldSummaries[tuple] = HeldSummaries()
        self.ended: dict[tuple[int, int], bool] = {}   # (run, env) -> its last recorded step ended an episode
        self.incomplete: list[str] = []                # what the closing line lists
        self._restore_client = None
        self._get_client = None
        self._reset_client = None
        self._length_before: Optional[float] = None
        self._ask_length_before = False
        self.malformed = 0
        self.report_dirty = False
        self._set_client = None
        self._sweep_wait_timer = None
        self._sweep_wait_started = None
        self._exit_requested = False
        self._shutting_down = False
        self._first_step_logged = False
        self.messages_received = 0
        self.env_kind = ""            # header.frame_id of the env's step messages, once seen
        self.agent_mode = ""          # mode of the newest episode summary, once seen

        self.step_codec, self.action_codec = MessageCodec(EnvStep), MessageCodec(Action)
        self.summary_codec = MessageCodec(EpisodeSummary)
        self.channels: dict[str, tuple[str, str]] = {}   # relative topic -> (resolved name, schema)
        self.subscriptions_made = []
        for entry in RECORDED_TOPICS:
            reader = getattr(self, entry.reader) if entry.reader else self._recorder_of(entry.topic)
            sub = self.create_subscription(entry.msg_type, entry.topic, reader, RECORD_QOS, raw=True)
            self.subscriptions_made.append(sub)
            self.channels[entry.topic] = (sub.topic_name, schema_name(entry.msg_type))
        expect_one_publisher(self, ENV_STEP, reader="the evaluator")  # two env nodes: say so
        self.report_pub = self.create_publisher(RiskReport, RISK_REPORT, 10)
        self.create_service(Trigger, START_SWEEP_SERVICE, self.on_start_sweep)
        self.create_service(Trigger, CANCEL_SWEEP_SERVICE, self.on_cancel_sweep)

        bag_dir = self.get_parameter("bag_dir").value
        try:
            self.bag = SplitBagWriter.create_fresh(
                bag_dir,
                max_episodes=self.get_parameter("max_bag_episodes").value,
                max_bytes=self.get_parameter("max_bag_size_mb").value * 1024 * 1024,
                topics={"env_step": self.channels[ENV_STEP][0], "action": self.channels[ACTION][0],
                        "episode_summary": self.channels[EPISODE_SUMMARY][0],
                        "risk_report": self.report_pub.topic_name},
                state_topic=None,   # the env node publishes joint_states itself: recorded as it came
                metadata={"node": self.get_fully_qualified_name(),
                          "alphas": str(list(self.alphas))})
        except OSError as error:
            raise SystemExit(f"cannot create a bag in bag_dir {bag_dir!r}: {error}") from None
        self.report_timer = None
        self._start_report_timer()
        self.get_logger().info(
            f"recording to {self.bag.path}; reports beside it (.json .csv .md); alphas "
            f"{list(self.alphas)}; recording " + ", ".join(f"'{name}'" for name, _ in self.channels.values()))
        if self.get_parameter("sweep_autostart").value:
            ok, message = self.start_sweep()
            if ok:
                self.get_logger().info(f"sweep_autostart: {message}")
            else:
                self.get_logger().error(f"sweep_autostart: {message}")
                self._finish_after_sweep(failed=True)

    # --- parameters ---------------------------------------------------------------------------
    def _declare_parameters(self):
        declare(self, "bag_dir", default_bag_dir(), describe(
            "Directory of the MCAP bags; each start writes a new timestamped file there "
            "(default: $RSRL_ROOT/bags if RSRL_ROOT is set, else ./bags).", read_only=True))
        self._declare_double_array("alphas", [0.1, 0.9], describe(
            "Tail levels a of VaR_a / CVaR_a in every report row (lower tail: the worst "
            "a-fraction of the returns).", constraints="each in (0, 1]"))
        declare(self, "report_period", 1.0, describe(
            "Seconds between RiskReport messages while evaluation episodes arrive (a report is "
            "also published at the end of each sweep level).", float_range=(0.05, 3600.0)))
        self._declare_double_array("sweep_pole_lengths", [], describe(
            "Pole lengths [m] of a sweep, e.g. [0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8]; empty: no "
            "sweep. A change applies to the next sweep.",
            constraints="positive, no length twice"))
        declare(self, "sweep_episodes", 100, describe(
            "Evaluation episodes counted per sweep length (episodes that ran with that length). "
            "A change applies to the next sweep.", int_range=(1, 10_000_000)))
        declare(self, "sweep_seed", 0, describe(
            "Seed of the sweep: level n resets the env (env/reset) with seed "
            "sweep_plan.level_seed(sweep_seed, n), so each level's counted episodes are the same in "
            "every run. A change applies to the next sweep.", int_range=(0, 2**31 - 1)))
        declare(self, "restore_pole_length", True, describe(
            "After a sweep (done, failed or cancelled), set the env's pole_length back to the value "
            "it had before the sweep; false: the env keeps the sweep's last length."))
        declare(self, "drain_timeout", 5.0, describe(
            "At shutdown, at most this many seconds to record what is still queued, until every "
            "episode with a summary is complete; what is still missing then is listed as incomplete.",
            float_range=(0.0, 600.0)))
        declare(self, "env_node", "rsrl_env", describe(
            "Name of the env node whose pole_length the sweep sets; relative names resolve in "
            "this node's namespace. A change applies to the next sweep."))
        declare(self, "env_timeout", 30.0, describe(
            "Seconds a sweep waits for the env node's parameter service before it stops with "
            "an error.", float_range=(0.1, 3600.0)))
        declare(self, "max_bag_episodes", 5000, describe(
            "Start a new part of the recording (<bag>.part-<n>.mcap) after this many episode "
            "summaries, like rosbag2's --max-bag-size: the MCAP writer's index grows with every "
            "episode, so a bounded part keeps the evaluator's memory flat. 0: one file.",
            int_range=(0, 100_000_000), read_only=True))
        declare(self, "max_bag_size_mb", 0, describe(
            "Also start a new part once the current one reaches this size in MiB (checked at "
            "episode ends). 0: no size limit.", int_range=(0, 1_000_000), read_only=True))
        declare(self, "sweep_autostart", False, describe(
            "Start the sweep when the node starts.", read_only=True))
        declare(self, "exit_when_done", False, describe(
            "Shut the node down once a sweep has finished (exit code 1 if it failed)."))

        # One pre-set callback only: rclpy concatenates the lists that several of them return.
        # `ros2 param set /rsrl_eval report_period 2` sends an INTEGER, `[1, 2]` an INTEGER_ARRAY
        accept_integers_for_doubles(self, DOUBLES, DOUBLE_ARRAYS)
        validate_changes(self, validators={
            "alphas": check_alphas,
            "report_period": lambda v: check_finite_in_range(v, 0.05, 3600.0, "s"),
            "sweep_pole_lengths": check_sweep_lengths,
            "env_node": self._check_env_node,
            "env_timeout": lambda v: check_finite_in_range(v, 0.1, 3600.0, "s"),
            "drain_timeout": lambda v: check_finite_in_range(v, 0.0, 600.0, "s"),
        }, frozen={})
        self.add_post_set_parameters_callback(self.on_parameters_set)
        for name, check in (("alphas", check_alphas), ("sweep_pole_lengths", check_sweep_lengths),
                            ("env_node", self._check_env_node)):
            reason = check(self.get_parameter(name).value)
            if reason is not None:
                raise SystemExit(f"parameter {name} {reason}")
        self.alphas = tuple(self.get_parameter("alphas").value)

    def _check_env_node(self, value) -> str | None:
        """check_node_name, and the sweep's service name must resolve to a valid ROS name here
        (ASCII, no token starting with a digit, length limit): else start_sweep would raise."""
        from rclpy.validate_full_topic_name import validate_full_topic_name
        reason = check_node_name(value)
        if reason is None:
            try:
                validate_full_topic_name(self.resolve_service_name(
                    str(value).rstrip("/") + "/set_parameters"), is_service=True)
            except Exception as error:  # RCLError / InvalidServiceNameException
                reason = f"must be a valid ROS node name, got {value!r} ({error})"
        return reason

    def _declare_double_array(self, name, default, descriptor):
        """A double array parameter; an integer array override (`-p x:=[1,2]`) is converted."""
        given = start_up_value(self, name)
        if isinstance(given, list) and given and all(
                isinstance(v, int) and not isinstance(v, bool) for v in given):
            value = [float(v) for v in given]
            self.declare_parameter(name, value, descriptor, ignore_override=True)
            return
        # Declared by type: an empty default list would leave rclpy no type to infer.
        self.declare_parameter(name, Parameter.Type.DOUBLE_ARRAY, descriptor)
        try:
            self.get_parameter(name)
        except ParameterUninitializedException:
            self.set_parameters([Parameter(name, Parameter.Type.DOUBLE_ARRAY, list(default))])

    def on_parameters_set(self, parameters):
        for p in parameters:
            if p.name == "alphas":
                self.alphas = tuple(p.value)
                self.report_dirty = True
            elif p.name == "report_period":
                self._start_report_timer()

    def _start_report_timer(self):
        if self.report_timer is not None:
            self.destroy_timer(self.report_timer)
        self.report_timer = self.create_timer(self.get_parameter("report_period").value,
                                              self.on_report_timer)

    # --- recording ----------------------------------------------------------------------------
    def _record(self, topic: str, data: bytes, stamp_ns: int = 0) -> None:
        name, schema = self.channels[topic]
        self.bag.write_cdr(name, schema, data, publish_time_ns=stamp_ns or None)

    def _recorder_of(self, topic: str):
        """The callback of a topic recorded as it came (no reader)."""
        def record(data: bytes) -> None:
            self.messages_received += 1
            if not self.bag.closed:
                self._record(topic, data)
        return record

    def on_env_step(self, data: bytes):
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
            self.get_logger().warning(
                f"{self.step_keys.missed} env steps never reached the recorder so far (it fell "
                "more than the publisher's queue depth behind; the bag has gaps)",
                throttle_duration_sec=5.0)
        self.env_kind = msg["header.frame_id"] or self.env_kind
        if not keep:
            return
        if not self._first_step_logged:
            self._first_step_logged = True
            self.get_logger().info(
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

    def _write_released_summaries(self):
        for data, summary in self.pending_summaries.release(self.step_keys, self.action_keys):
            self._record_summary(data, summary)

    def _record_summary(self, data: bytes, summary: dict) -> None:
        self._record(EPISODE_SUMMARY, data, stamp_of(summary))
        self.bag.end_summary()

    def _new_run(self, msg: dict):
        """A run of the env node not seen before: note it in the bag's metadata and the log."""
        started = int(msg["run_started.sec"]) * 1_000_000_000 + int(msg["run_started.nanosec"])
        n = len(msg["env_id"])
        self.bag.write_run(int(msg["run_id"]), started, env_kind=msg["header.frame_id"], num_envs=n)
        self.get_logger().info(
            f"recording run {run_id_text(int(msg['run_id']))} of the env node ({msg['header.frame_id']} "
            f"x{n}; run {len(self.step_keys.runs)} of this bag)")

    def on_action(self, data: bytes):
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

    def _malformed(self, what, error):
        self.malformed += 1
        self.get_logger().warning(f"not recorded: malformed {what} ({error}); "
                                  f"{self.malformed} so far", throttle_duration_sec=2.0)

    @staticmethod
    def episode_key(msg: dict) -> EpisodeKey:
        return EpisodeKey(int(msg["run_id"]), int(msg["env_id"]), int(msg["episode"]))

    def on_episode(self, data: bytes):
        self.messages_received += 1
        try:
            msg = self.summary_codec.decode(data)
        except CdrError as error:
            self._malformed("EpisodeSummary", error)
            return
        # A recorder can take a summary before the last steps of its episode or the answer to
        # the last one (one queue per topic); writing it only after them keeps a cut bag free of
        # summaries of episodes whose steps or actions are not in it (the write flushes to disk).
        key = self.episode_key(msg)
        length = int(msg["length"])
        if self.step_keys.episode_recorded(key, length) and self.action_keys.episode_recorded(key, length):
            self._record_summary(data, msg)
        else:
            self.pending_summaries.hold(key, length, (data, msg))
        mode, episode_return, pole_length = msg["mode"], float(msg["episode_return"]), float(msg["pole_length"])
        if msg["algorithm"]:  # the agent's, also when no eval episode ever comes
            self.algorithm, self.beta = msg["algorithm"], float(msg["beta"])
        if mode not in MODES:
            self.get_logger().warning(
                f"episode {key.env_id}/{key.episode} has mode {mode!r}, not one of {MODES}: "
                "recorded, not counted", throttle_duration_sec=5.0)
            return
        self.episodes_seen[mode] += 1
        self.agent_mode = mode
        if mode != "eval":
            return
        if not (math.isfinite(episode_return) and math.isfinite(pole_length)):
            self.get_logger().warning(
                f"eval episode {key.env_id}/{key.episode} has return {episode_return} and "
                f"pole_length {pole_length}: recorded, not counted")
            return
        self.follow_tally.add(pole_length, episode_return, key)
        self.report_dirty = True
        if self.sweep is not None:
            self._sweep_outcome(self.sweep.count(pole_length, episode_return, key), key, pole_length)

    def _sweep_outcome(self, outcome: str, key=None, pole_length: float = 0.0) -> bool:
        """Act on a SweepPlan.count() outcome; True if the level (or the sweep) ended."""
        if outcome == LEVEL_DONE:
            self._level_done()
            self._request_sweep_length()
            return True
        if outcome == SWEEP_DONE:
            self._level_done()
            self._sweep_done()
            return True
        if outcome == NOT_COUNTED and self.sweep is not None and self.sweep.running and key is not None:
            self.get_logger().debug(
                f"eval episode {key} at {pole_length:g} m not counted ({self.sweep.progress()})")
        return False

    # --- reports ------------------------------------------------------------------------------
    def _counts(self, tally: ReturnTally) -> dict:
        return {
            "bag": str(self.bag.path),
            "node": self.get_fully_qualified_name(),
            "runs": [run_id_text(r) for r in self.step_keys.runs],
            "eval_episodes_seen": self.episodes_seen["eval"],
            "train_episodes_seen": self.episodes_seen["train"],
            "eval_episodes_not_in_report": self.episodes_seen["eval"] - len(tally),
            "duplicate_steps_dropped": self.step_keys.dropped,
            "duplicate_actions_dropped": self.action_keys.dropped,
            "env_steps_missed": self.step_keys.missed,
        }

    def cumulative_report(self) -> reports.Report:
        """Every eval episode of the recording by pole length: the sweeps' and those run by hand
        (a pole length set with `ros2 param set`); written to <bag>.json/.csv/.md."""
        info = {"source": "all eval episodes",
                "sweep": self.sweep_info(len(self.sweeps)) if self.sweeps else None,
                "sweeps": [self.sweep_info(n) for n in range(1, len(self.sweeps) + 1)],
                **self._counts(self.follow_tally)}
        return reports.build_report(self.follow_tally.returns_by_length(), self.alphas,
                                    algorithm=self.algorithm, beta=self.beta,
                                    episodes_by_length=self.follow_tally.episodes_by_length(), info=info)

    def sweep_report(self, number: int) -> reports.Report:
        """The counted episodes of sweep `number` (1-based); written to <bag>.sweep-<n>.*."""
        plan = self.sweeps[number - 1]
        info = {"source": f"sweep {number}", "sweep": self.sweep_info(number),
                **self._counts(plan.tally)}
        return reports.build_report(plan.tally.returns_by_length(), self.alphas,
                                    algorithm=self.algorithm, beta=self.beta,
                                    episodes_by_length=plan.tally.episodes_by_length(), info=info)

    def sweep_info(self, number: int) -> dict:
        return {"number": number, **self.sweeps[number - 1].as_dict()}

    def current_report(self) -> reports.Report:
        """What the RiskReport topic shows: the latest sweep's rows once a sweep has started,
        every eval episode before that."""
        return self.sweep_report(len(self.sweeps)) if self.sweeps else self.cumulative_report()

    def publish_report(self, report: reports.Report | None = None) -> reports.Report:
        report = report or self.current_report()
        fields = reports.risk_report_fields(report)
        msg = RiskReport()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.algorithm, msg.beta, msg.alphas = fields["algorithm"], fields["beta"], fields["alphas"]
        msg.rows = [RiskRow(**row) for row in fields["rows"]]
        for row_msg, row in zip(msg.rows, report.rows):  # which episodes each row counts
            row_msg.counted_run_id = [run_id for run_id, _, _ in row.episodes]
            row_msg.counted_env_id = [env_id for _, env_id, _ in row.episodes]
            row_msg.counted_episode = [episode for _, _, episode in row.episodes]
        self.report_pub.publish(msg)
        if not self.bag.closed:
            self.bag.write_risk_report(msg, topic=self.report_pub.topic_name)
        self.report_dirty = False
        return report

    def on_report_timer(self):
        if self.report_dirty:
            self.publish_report()

    def write_files(self, report: reports.Report, label: str | None = None) -> dict:
        try:
            return reports.write_report_files(report, self.bag.path, label)
        except OSError as error:
            self.get_logger().error(f"could not write the report beside {self.bag.path}: {error}")
            return {}

    def write_sweep_and_cumulative_files(self) -> dict:
        """<bag>.sweep-<n>.* for the latest sweep (never overwritten by a later one) and the
        cumulative <bag>.*; returns the sweep's paths."""
        number = len(self.sweeps)
        paths = self.write_files(self.sweep_report(number), f"sweep-{number}")
        self.write_files(self.cumulative_report())
        return paths

    # --- sweep --------------------------------------------------------------------------------
    def on_start_sweep(self, request: Trigger.Request, response: Trigger.Response):
        response.success, response.message = self.start_sweep()
        # (rclpy refuses one call site logging at two severities, hence two calls)
        if response.success:
            self.get_logger().info(f"{START_SWEEP_SERVICE}: {response.message}")
        else:
            self.get_logger().warning(f"{START_SWEEP_SERVICE} refused: {response.message}")
        return response

    def start_sweep(self) -> tuple[bool, str]:
        if self.sweep is not None and self.sweep.running:
            return False, f"a sweep is already running ({self.sweep.progress()})"
        if self._exit_requested:
            return False, "the node is shutting down (exit_when_done)"
        lengths = list(self.get_parameter("sweep_pole_lengths").value)
        if not lengths:
            return False, "no sweep lengths: set the parameter sweep_pole_lengths first"
        spec = ENV_SPECS.get(self.env_kind)
        if spec is not None:   # known once an env step has arrived
            for length in lengths:
                reason = spec.check_length(length)
                if reason is not None:
                    return False, f"sweep_pole_lengths: {reason} (the env node runs {spec.kind})"
        if self.agent_mode == "train":
            return False, ("the agent is training (its newest episode was a training episode): a "
                           "sweep would change the pole length under it; switch it to eval first, "
                           "e.g. ros2 param set /rsrl_agent mode eval")
        self.sweep = SweepPlan(lengths, self.get_parameter("sweep_episodes").value,
                               seed=self.get_parameter("sweep_seed").value)
        self.sweeps.append(self.sweep)
        env_node = self.get_parameter("env_node").value.rstrip("/")
        self._set_client = self._client(self._set_client, SetParameters, env_node + "/set_parameters")
        self._get_client = self._client(self._get_client, GetParameters, env_node + "/get_parameters")
        # the env's reset service is in the env node's namespace
        namespace = env_node.rsplit("/", 1)[0] if "/" in env_node else ""
        reset = (namespace + "/" if namespace or env_node.startswith("/") else "") + RESET_SERVICE
        self._reset_client = self._client(self._reset_client, Reset, reset)
        self.report_dirty = True
        self._length_before = None
        self._ask_length_before = bool(self.get_parameter("restore_pole_length").value)
        self._request_sweep_length()
        return True, (f"sweep over {len(lengths)} pole lengths {lengths} m, "
                      f"{self.sweep.episodes_per_length} eval episodes each, sweep_seed "
                      f"{self.sweep.seed}, via {self._set_client.service_name} and "
                      f"{self._reset_client.service_name}")

    def _client(self, client, srv_type, name: str):
        """A client of the service `name` (resolved here), reusing `client` if it is that one."""
        service = self.resolve_service_name(name)
        if client is not None and client.service_name == service:
            return client
        if client is not None:
            self.destroy_client(client)
        return self.create_client(srv_type, service)

    def _on_length_before(self, future, plan: SweepPlan):
        if plan is not self.sweep or not plan.running:
            return
        result = future.result() if future.exception() is None else None
        if result is not None and result.values and result.values[0].type == 3:   # PARAMETER_DOUBLE
            self._length_before = float(result.values[0].double_value)
        else:
            self.get_logger().warning("sweep: could not read the env's pole_length; it keeps the "
                                      "sweep's last length afterwards")
        self._request_sweep_length()

    def on_cancel_sweep(self, request: Trigger.Request, response: Trigger.Response):
        if self.sweep is None or not self.sweep.running:
            response.success, response.message = False, "no sweep is running"
            return response
        progress = self.sweep.progress()
        self._cancel_sweep_wait()
        self._sweep_failed(f"cancelled through {CANCEL_SWEEP_SERVICE} ({progress})")
        response.success, response.message = True, f"sweep cancelled ({progress})"
        return response

    def _request_sweep_length(self):
        """Send the current level's length to the env (after its service appears); never waits."""
        if self._shutting_down:
            return
        if self._set_client.service_is_ready():
            self._cancel_sweep_wait()
            if self._ask_length_before:   # first the length to set back afterwards
                self._ask_length_before = False
                future = self._get_client.call_async(GetParameters.Request(names=["pole_length"]))
                future.add_done_callback(lambda f, plan=self.sweep: self._on_length_before(f, plan))
                return
            length = self.sweep.current_length
            request = SetParameters.Request(parameters=[
                Parameter("pole_length", Parameter.Type.DOUBLE, length).to_parameter_msg()])
            future = self._set_client.call_async(request)
            future.add_done_callback(lambda f, plan=self.sweep, value=length:
                                     self._on_length_set(f, plan, value))
            self.sweep.awaiting_reset()
            self.get_logger().info(f"sweep: setting pole_length {length:g} m on "
                                   f"{self._set_client.service_name} ({self.sweep.progress()})")
            return
        now = self.get_clock().now()
        if self._sweep_wait_timer is None:
            self._sweep_wait_started = now
            self._sweep_wait_timer = self.create_timer(0.2, self._request_sweep_length)
            self.get_logger().info(f"sweep: waiting for {self._set_client.service_name}")
        elif (now - self._sweep_wait_started).nanoseconds * 1e-9 > \
                self.get_parameter("env_timeout").value:
            self._cancel_sweep_wait()
            self._sweep_failed(
                f"no parameter service {self._set_client.service_name} after "
                f"{self.get_parameter('env_timeout').value:g} s: is the env node running, and is "
                "env_node its name (in this node's namespace)?")

    def _cancel_sweep_wait(self):
        if self._sweep_wait_timer is not None:
            self.destroy_timer(self._sweep_wait_timer)
            self._sweep_wait_timer = None

    def _on_length_set(self, future, plan: SweepPlan, length: float):
        if plan is not self.sweep or not plan.running:
            return
        error = future.exception()
        if error is not None:
            self._sweep_failed(f"setting pole_length {length:g} m failed: {error}")
            return
        results = future.result().results
        if not results or not results[0].successful:
            reason = results[0].reason if results else "no result in the response"
            self._sweep_failed(f"the env node refused pole_length {length:g} m: {reason}")
            return
        seed = plan.reset_seed
        request = Reset.Request(use_seed=True, seed=seed)
        future = self._reset_client.call_async(request)
        future.add_done_callback(lambda f, level=plan.level: self._on_level_reset(f, plan, level, seed))
        self.get_logger().info(f"sweep: pole_length {length:g} m set; resetting the env with seed "
                               f"{seed} ({plan.progress()})")

    def _on_level_reset(self, future, plan: SweepPlan, level: int, seed: int):
        if plan is not self.sweep or not plan.running or plan.level != level:
            return
        error = future.exception()
        response = future.result() if error is None else None
        if response is None or not response.success:
            self._sweep_failed(f"resetting the env with seed {seed} failed: "
                               f"{error or (response.message if response is not None else 'no answer')}")
            return
        first = dict(enumerate(int(e) for e in response.episodes)) or {0: int(response.episode)}
        self.get_logger().info(
            f"sweep: env reset with seed {seed} (run {run_id_text(int(response.run_id))}, episode "
            f"{sorted(set(first.values()))} starts now); counting eval episodes from there ({plan.progress()})")
        for outcome in plan.level_started(int(response.run_id), first):
            if self._sweep_outcome(outcome):
                break

    def _level_done(self):
        report = self.publish_report()
        level = self.sweep.lengths[self.sweep.level - 1]
        row = next((r for r in report.rows if abs(r.pole_length - level) < 1e-9), None)
        mean = f", mean return {float(row.summary.mean):.2f}" if row is not None else ""
        self.get_logger().info(
            f"sweep: pole_length {level:g} m done ({self.sweep.episodes_per_length} episodes"
            f"{mean}); {self.sweep.progress()}")

    def _sweep_done(self):
        paths = self.write_sweep_and_cumulative_files()
        self.get_logger().info(
            f"sweep {len(self.sweeps)} done; report in {', '.join(str(p) for p in paths.values())} "
            f"(all eval episodes so far: {self.bag.path.with_suffix('.json').name})\n"
            + reports.to_markdown(self.sweep_report(len(self.sweeps))))
        self._restore_length(lambda: self._finish_after_sweep(failed=False))

    def _sweep_failed(self, reason: str):
        self.sweep.fail(reason)
        self.get_logger().error(f"sweep stopped: {reason}")
        self.publish_report()
        self.write_sweep_and_cumulative_files()
        self._restore_length(lambda: self._finish_after_sweep(failed=True))

    def _restore_length(self, then):
        """Set the env's pole_length back to its value before the sweep (restore_pole_length),
        then call `then` (also when there is nothing to restore or the call fails)."""
        length, self._length_before = self._length_before, None
        if length is None or self._set_client is None or not self._set_client.service_is_ready():
            then()
            return
        request = SetParameters.Request(parameters=[
            Parameter("pole_length", Parameter.Type.DOUBLE, length).to_parameter_msg()])

        def restored(future):
            ok = future.exception() is None and future.result().results and future.result().results[0].successful
            if ok:
                self.get_logger().info(f"sweep: pole_length set back to {length:g} m (restore_pole_length)")
            else:
                self.get_logger().warning(f"sweep: could not set pole_length back to {length:g} m")
            then()

        self._set_client.call_async(request).add_done_callback(restored)

    def _finish_after_sweep(self, failed: bool):
        if self._shutting_down:
            return
        if self.get_parameter("exit_when_done").value and not self._exit_requested:
            code = 1 if failed else 0
            self.get_logger().info(f"exit_when_done: shutting down (exit code {code})")
            self._exit_requested = True
            request_exit(code)   # the spin loop ends after this callback; on_shutdown() drains and closes

    # --- shutdown -----------------------------------------------------------------------------
    def _drain(self, quiet_s: float = 0.05):
        """Record what is queued or in flight at the stop, so Ctrl-C or exit_when_done cuts no
        episode the bag has a summary of: the summary that ends a sweep can overtake the last
        steps of its episode, and a recorder under load is seconds behind the loop. Spins until
        no summary is held and `quiet_s` passed twice without a message, at most drain_timeout."""
        from rclpy.executors import SingleThreadedExecutor

        for timer in (self.report_timer, self._sweep_wait_timer):
            if timer is not None:
                self.destroy_timer(timer)  # a due timer would end the drain early
        self.report_timer = self._sweep_wait_timer = None
        executor = SingleThreadedExecutor(context=self.context)
        executor.add_node(self)
        deadline = time.monotonic() + self.get_parameter("drain_timeout").value
        idle = 0
        try:
            while (idle < 2 or len(self.pending_summaries)) and time.monotonic() < deadline:
                before = self.messages_received
                executor.spin_once(timeout_sec=quiet_s)
                idle = idle + 1 if self.messages_received == before else 0
        finally:
            executor.remove_node(self)
            executor.shutdown(timeout_sec=0.0)

    def list_incomplete(self) -> list[str]:
        """Every episode the bag does not hold whole, as a metadata record each: the summaries
        still held (their steps or actions never came: the summary is kept in the record, not
        written as a message) and the episodes cut off at the stop (no last step, no summary)."""
        lines = []
        held_keys = set()
        for _data, summary in self.pending_summaries.release_all():
            key = self.episode_key(summary)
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

    def on_shutdown(self):
        """Record the queued messages; list what is incomplete; final report published, written
        beside the bag and logged; then the bag is closed with its summary."""
        self._shutting_down = True
        try:
            self._drain()
        except Exception as error:  # the context may already be gone (e.g. ExternalShutdown)
            self.get_logger().warning(f"could not record the queued messages: {error}")
        try:
            self.incomplete = self.list_incomplete()
            self.publish_report()
            if self.sweep is not None and self.sweep.running:  # stopped mid-sweep: its part so far
                self.write_files(self.sweep_report(len(self.sweeps)), f"sweep-{len(self.sweeps)}")
            report = self.cumulative_report()
            paths = self.write_files(report)
        finally:
            self.bag.close()
        parts = f" and {len(self.bag.parts) - 1} more part(s)" if len(self.bag.parts) > 1 else ""
        incomplete = (f"{len(self.incomplete)} incomplete episode(s): " + "; ".join(self.incomplete)
                      if self.incomplete else "every episode with a summary complete")
        self.get_logger().info(
            f"closed {self.bag.path}{parts} ({self.bag.message_count} messages; "
            f"{self.episodes_seen['eval']} eval and {self.episodes_seen['train']} train episodes; "
            f"{incomplete}; dropped duplicates: {self.step_keys.dropped} steps, {self.action_keys.dropped} "
            f"actions); report in {', '.join(str(p) for p in paths.values()) or '(not written)'}\n"
            + reports.to_markdown(report))


def main(args=None):
    raise SystemExit(run(EvalNode, args))


if __name__ == "__main__":
    main()
