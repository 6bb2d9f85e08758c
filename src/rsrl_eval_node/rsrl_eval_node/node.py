"""eval_node: records a run to MCAP and reports risk metrics per pole length (thin rclpy adapter).

Subscribes `env/step` (rsrl_msgs/EnvStep), `agent/action` (rsrl_msgs/Action),
`agent/episode` (rsrl_msgs/EpisodeSummary) and `agent/metrics` (rsrl_msgs/AgentMetrics) and records them, plus the state as
sensor_msgs/JointState, to a new MCAP file in `bag_dir` (bag_writer: never overwrites; each
finished episode is flushed to disk, so a SIGKILL loses at most the episodes in progress).
Episodes are keyed by (run_id, env_id, episode): the env node draws a new run id at each start
(its episode counters restart at 0), and each new run is noted in the bag's metadata. The env
node republishes an unanswered step (resend) and the agent answers it again: such duplicates are
left out of the bag and counted; steps that never arrived are counted as missed and warned about
(stream_keys holds that logic, without ROS). Ctrl-C (or exit_when_done) first records what is
still queued, then closes the bag with its summary and writes the final report.

Finished evaluation episodes (EpisodeSummary.mode == "eval") feed the risk metrics per pole
length (risk_metrics via report.py); training episodes are recorded only. The node publishes an
rsrl_msgs/RiskReport on `eval/risk_report` (at most every `report_period` seconds while eval
episodes arrive, and at the end of each sweep level). Files beside the bag: each sweep n gets
<bag>.sweep-<n>.json/.csv/.md with its counted episodes (written when it ends, or at shutdown
if it is still running); <bag>.json/.csv/.md is the cumulative table of every eval episode
(sweeps and episodes evaluated by hand alike), rewritten at the end of each sweep and on shutdown.

Sweep (`sweep_pole_lengths`, `sweep_episodes`): for each length the node sets the env node's
`pole_length` through its parameter service (what `ros2 param set` does), checks the answer,
then waits until `sweep_episodes` eval episodes that ran with that length have finished
(sweep_plan.SweepPlan). Start it with the Trigger service `eval/start_sweep` or
`sweep_autostart`; `exit_when_done` ends the node afterwards (exit code 1 if the sweep failed).
Once a sweep has started, the RiskReport topic shows the latest sweep's counted episodes;
before that, every eval episode grouped by whatever lengths the episodes carry.

Everything is asynchronous on one single-threaded executor: service calls return futures whose
done-callbacks continue the sweep; no callback waits.
"""
from __future__ import annotations

import math
import os
from pathlib import Path

from rcl_interfaces.srv import SetParameters
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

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
from rsrl_common.topics import ACTION, AGENT_METRICS, ENV_STEP, EPISODE_SUMMARY, RISK_REPORT
from rsrl_eval_node import report as reports
from rsrl_eval_node.bag_writer import SplitBagWriter, to_plain
from rsrl_eval_node.stream_keys import EpisodeKey, HeldSummaries, KeyTracker
from rsrl_eval_node.sweep_plan import LEVEL_DONE, NOT_COUNTED, SWEEP_DONE, ReturnTally, SweepPlan, check_sweep_lengths
from rsrl_msgs.msg import Action, AgentMetrics, EnvStep, EpisodeSummary, RiskReport, RiskRow

START_SWEEP_SERVICE = "eval/start_sweep"
CANCEL_SWEEP_SERVICE = "eval/cancel_sweep"
MODES = ("train", "eval")
# The recorder is not in the lockstep loop, so it can fall behind it (a starved core, an fsync).
# Its queue is deeper than the writers' (topics.STREAM_PUBLISH_QOS, KEEP_LAST 5,000): what DDS
# has delivered waits here until the recorder gets the CPU (bench/bench_recording.py --hog).
RECORD_QOS = QoSProfile(depth=10_000, reliability=ReliabilityPolicy.RELIABLE,
                        history=HistoryPolicy.KEEP_LAST)
ENV_STEP_ARRAYS = ("env_id", "episode", "step", "reward", "terminated", "truncated", "pole_length")
DOUBLES = ("report_period", "env_timeout")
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


def subset_entries(msg, keep: list[int], per_env_fields, observation_size: int = 0):
    """The message as a plain dict with only the entries `keep` of its per-env arrays."""
    plain = to_plain(msg)
    for name in per_env_fields:
        plain[name] = [plain[name][i] for i in keep]
    if observation_size:
        obs = plain["observation"]
        d = observation_size
        plain["observation"] = [v for i in keep for v in obs[i * d:(i + 1) * d]]
    return plain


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
        self.pending_summaries: HeldSummaries[EpisodeSummary] = HeldSummaries()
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

        self.step_sub = self.create_subscription(EnvStep, ENV_STEP, self.on_env_step, RECORD_QOS)
        expect_one_publisher(self, ENV_STEP, reader="the evaluator")  # two env nodes: say so
        self.action_sub = self.create_subscription(Action, ACTION, self.on_action, RECORD_QOS)
        self.episode_sub = self.create_subscription(
            EpisodeSummary, EPISODE_SUMMARY, self.on_episode, RECORD_QOS)
        self.metrics_sub = self.create_subscription(   # recorded as it comes (agent_node: metrics_every)
            AgentMetrics, AGENT_METRICS, lambda msg: self.bag.write_agent_metrics(msg, topic=self.metrics_sub.topic_name),
            RECORD_QOS)
        self.report_pub = self.create_publisher(RiskReport, RISK_REPORT, 10)
        self.create_service(Trigger, START_SWEEP_SERVICE, self.on_start_sweep)
        self.create_service(Trigger, CANCEL_SWEEP_SERVICE, self.on_cancel_sweep)

        namespace = self.get_namespace().rstrip("/")
        bag_dir = self.get_parameter("bag_dir").value
        try:
            self.bag = SplitBagWriter.create_fresh(
                bag_dir,
                max_episodes=self.get_parameter("max_bag_episodes").value,
                max_bytes=self.get_parameter("max_bag_size_mb").value * 1024 * 1024,
                topics={"env_step": self.step_sub.topic_name, "action": self.action_sub.topic_name,
                        "episode_summary": self.episode_sub.topic_name,
                        "risk_report": self.report_pub.topic_name, "agent_metrics": self.metrics_sub.topic_name},
                state_topic=namespace + "/env_state/env_{env_id}",
                metadata={"node": self.get_fully_qualified_name(),
                          "alphas": str(list(self.alphas))})
        except OSError as error:
            raise SystemExit(f"cannot create a bag in bag_dir {bag_dir!r}: {error}") from None
        self.report_timer = None
        self._start_report_timer()
        self.get_logger().info(
            f"recording to {self.bag.path}; reports beside it (.json .csv .md); alphas "
            f"{list(self.alphas)}; subscribed to '{self.step_sub.topic_name}', "
            f"'{self.action_sub.topic_name}', '{self.episode_sub.topic_name}', '{self.metrics_sub.topic_name}'")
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
    def on_env_step(self, msg: EnvStep):
        self.messages_received += 1
        n = len(msg.env_id)
        if any(len(getattr(msg, f)) != n for f in ENV_STEP_ARRAYS[1:]) or \
                len(msg.observation) != n * msg.observation_size:
            self._malformed("EnvStep", "per-environment arrays of different lengths")
            return
        missed, runs = self.step_keys.missed, len(self.step_keys.runs)
        keep = self.step_keys.fresh(msg.run_id, msg.env_id, msg.episode, msg.step)
        if len(self.step_keys.runs) > runs:
            self._new_run(msg)
        if self.step_keys.missed > missed:
            self.get_logger().warning(
                f"{self.step_keys.missed} env steps never reached the recorder so far (it fell "
                "more than the publisher's queue depth behind; the bag has gaps)",
                throttle_duration_sec=5.0)
        self.env_kind = msg.header.frame_id or self.env_kind
        if not keep:
            return
        if not self._first_step_logged:
            self._first_step_logged = True
            self.get_logger().info(
                f"first EnvStep recorded: {msg.header.frame_id} x{len(msg.env_id)}, episode "
                f"{list(msg.episode)} step {list(msg.step)}")
        if len(keep) < len(msg.env_id):
            msg = subset_entries(msg, keep, ENV_STEP_ARRAYS, msg.observation_size)
        try:
            self.bag.write_env_step(msg, topic=self.step_sub.topic_name)
        except ValueError as error:  # inconsistent arrays: nothing sensible to record
            self._malformed("EnvStep", error)
        self._write_released_summaries()

    def _write_released_summaries(self):
        for summary in self.pending_summaries.release(self.step_keys, self.action_keys):
            self.bag.write_episode_summary(summary, topic=self.episode_sub.topic_name)

    def _new_run(self, msg: EnvStep):
        """A run of the env node not seen before: note it in the bag's metadata and the log."""
        started = msg.run_started.sec * 1_000_000_000 + msg.run_started.nanosec
        self.bag.write_run(msg.run_id, started, env_kind=msg.header.frame_id,
                           num_envs=len(msg.env_id))
        self.get_logger().info(
            f"recording run {run_id_text(msg.run_id)} of the env node ({msg.header.frame_id} "
            f"x{len(msg.env_id)}; run {len(self.step_keys.runs)} of this bag)")

    def on_action(self, msg: Action):
        self.messages_received += 1
        if not (len(msg.env_id) == len(msg.episode) == len(msg.step) == len(msg.action)):
            self._malformed("Action", "arrays of different lengths")
            return
        keep = self.action_keys.fresh(msg.run_id, msg.env_id, msg.episode, msg.step)
        if not keep:
            return
        if len(keep) < len(msg.env_id):
            msg = subset_entries(msg, keep, ("env_id", "episode", "step", "action"))
        self.bag.write_action(msg, topic=self.action_sub.topic_name)
        if len(self.pending_summaries):
            self._write_released_summaries()

    def _malformed(self, what, error):
        self.malformed += 1
        self.get_logger().warning(f"not recorded: malformed {what} ({error}); "
                                  f"{self.malformed} so far", throttle_duration_sec=2.0)

    @staticmethod
    def episode_key(msg: EpisodeSummary) -> EpisodeKey:
        return EpisodeKey(int(msg.run_id), int(msg.env_id), int(msg.episode))

    def on_episode(self, msg: EpisodeSummary):
        self.messages_received += 1
        # A recorder can take a summary before the last steps of its episode or the answer to
        # the last one (one queue per topic); writing it only after them keeps a cut bag free of
        # summaries of episodes whose steps or actions are not in it (the write flushes to disk).
        key = self.episode_key(msg)
        if self.step_keys.episode_recorded(key, msg.length) and \
                self.action_keys.episode_recorded(key, msg.length):
            self.bag.write_episode_summary(msg, topic=self.episode_sub.topic_name)
        else:
            self.pending_summaries.hold(key, msg.length, msg)
        if msg.algorithm:  # the agent's, also when no eval episode ever comes
            self.algorithm, self.beta = msg.algorithm, msg.beta
        if msg.mode not in MODES:
            self.get_logger().warning(
                f"episode {msg.env_id}/{msg.episode} has mode {msg.mode!r}, not one of {MODES}: "
                "recorded, not counted", throttle_duration_sec=5.0)
            return
        self.episodes_seen[msg.mode] += 1
        self.agent_mode = msg.mode
        if msg.mode != "eval":
            return
        if not (math.isfinite(msg.episode_return) and math.isfinite(msg.pole_length)):
            self.get_logger().warning(
                f"eval episode {msg.env_id}/{msg.episode} has return {msg.episode_return} and "
                f"pole_length {msg.pole_length}: recorded, not counted")
            return
        self.follow_tally.add(msg.pole_length, msg.episode_return, key)
        self.report_dirty = True
        if self.sweep is not None:
            outcome = self.sweep.count(msg.pole_length, msg.episode_return, key)
            if outcome == LEVEL_DONE:
                self._level_done()
                self._request_sweep_length()
            elif outcome == SWEEP_DONE:
                self._level_done()
                self._sweep_done()
            elif outcome == NOT_COUNTED and self.sweep.running:
                self.get_logger().debug(
                    f"eval episode {key} at {msg.pole_length:g} m not counted ({self.sweep.progress()})")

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
        self.sweep = SweepPlan(lengths, self.get_parameter("sweep_episodes").value)
        self.sweeps.append(self.sweep)
        service = self.resolve_service_name(
            self.get_parameter("env_node").value.rstrip("/") + "/set_parameters")
        if self._set_client is None or self._set_client.service_name != service:
            if self._set_client is not None:
                self.destroy_client(self._set_client)
            self._set_client = self.create_client(SetParameters, service)
        self.report_dirty = True
        self._request_sweep_length()
        return True, (f"sweep over {len(lengths)} pole lengths {lengths} m, "
                      f"{self.sweep.episodes_per_length} eval episodes each, via "
                      f"{self._set_client.service_name}")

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
            length = self.sweep.current_length
            request = SetParameters.Request(parameters=[
                Parameter("pole_length", Parameter.Type.DOUBLE, length).to_parameter_msg()])
            future = self._set_client.call_async(request)
            future.add_done_callback(lambda f, plan=self.sweep, value=length:
                                     self._on_length_set(f, plan, value))
            self.sweep.length_requested()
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
        self.get_logger().info(
            f"sweep: env uses pole_length {length:g} m from its next episode; counting eval "
            f"episodes that ran with it ({plan.progress()})")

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
        self._finish_after_sweep(failed=False)

    def _sweep_failed(self, reason: str):
        self.sweep.fail(reason)
        self.get_logger().error(f"sweep stopped: {reason}")
        self.publish_report()
        self.write_sweep_and_cumulative_files()
        self._finish_after_sweep(failed=True)

    def _finish_after_sweep(self, failed: bool):
        if self._shutting_down:
            return
        if self.get_parameter("exit_when_done").value and not self._exit_requested:
            code = 1 if failed else 0
            self.get_logger().info(f"exit_when_done: shutting down (exit code {code})")
            self._exit_requested = True
            request_exit(code)   # the spin loop ends after this callback; on_shutdown() drains and closes

    # --- shutdown -----------------------------------------------------------------------------
    def _drain(self, budget_s: float = 1.0, quiet_s: float = 0.05):
        """Record what is queued or in flight at the stop (until `quiet_s` passes without a
        message, at most `budget_s`), so Ctrl-C or exit_when_done cuts no episode's tail: the
        summary that ends a sweep can overtake the last steps of its episode."""
        from rclpy.executors import SingleThreadedExecutor

        for timer in (self.report_timer, self._sweep_wait_timer):
            if timer is not None:
                self.destroy_timer(timer)  # a due timer would end the drain early
        self.report_timer = self._sweep_wait_timer = None
        executor = SingleThreadedExecutor(context=self.context)
        executor.add_node(self)
        deadline = self.get_clock().now().nanoseconds + int(budget_s * 1e9)
        idle = 0
        try:
            while idle < 2 and self.get_clock().now().nanoseconds < deadline:
                before = self.messages_received
                executor.spin_once(timeout_sec=quiet_s)
                idle = idle + 1 if self.messages_received == before else 0
        finally:
            executor.remove_node(self)
            executor.shutdown(timeout_sec=0.0)

    def on_shutdown(self):
        """Record the queued messages; final report published, written beside the bag and
        logged; then the bag is closed with its summary."""
        self._shutting_down = True
        try:
            self._drain()
        except Exception as error:  # the context may already be gone (e.g. ExternalShutdown)
            self.get_logger().warning(f"could not record the queued messages: {error}")
        try:
            for held in self.pending_summaries.release_all():  # their steps never came
                self.bag.write_episode_summary(held, topic=self.episode_sub.topic_name)
            self.publish_report()
            if self.sweep is not None and self.sweep.running:  # stopped mid-sweep: its part so far
                self.write_files(self.sweep_report(len(self.sweeps)), f"sweep-{len(self.sweeps)}")
            report = self.cumulative_report()
            paths = self.write_files(report)
        finally:
            self.bag.close()
        parts = f" and {len(self.bag.parts) - 1} more part(s)" if len(self.bag.parts) > 1 else ""
        self.get_logger().info(
            f"closed {self.bag.path}{parts} ({self.bag.message_count} messages; "
            f"{self.episodes_seen['eval']} eval and {self.episodes_seen['train']} train episodes; "
            f"dropped duplicates: {self.step_keys.dropped} steps, {self.action_keys.dropped} "
            f"actions); report in {', '.join(str(p) for p in paths.values()) or '(not written)'}\n"
            + reports.to_markdown(report))


def main(args=None):
    raise SystemExit(run(EvalNode, args))


if __name__ == "__main__":
    main()
