"""eval_node: records a run to MCAP and reports risk metrics per pole length, or per value of
another physical parameter (thin rclpy adapter).

Subscribes the topics of recorder.RECORDED_TOPICS (env/step, agent/action, agent/episode,
agent/metrics and the env node's joint_states) as raw CDR bytes; the Recorder writes them to a
new MCAP file in `bag_dir` (never overwritten; each finished episode flushed, so a SIGKILL loses
at most the episodes in progress). Episodes are keyed by (run_id, env_id, episode); duplicates
from the env's resends are left out and counted, missed steps counted and warned about. Ctrl-C
(or exit_when_done) first records what is still queued, until every episode with a summary is
complete or `drain_timeout` ends; an episode the bag lacks part of is listed as incomplete
(a `rsrl_incomplete_episode` record and the closing log line), never written as if whole.

Finished eval episodes feed the Reporter: rsrl_msgs/RiskReport on `eval/risk_report` (at most
every `report_period` s while eval episodes arrive, and at the end of each sweep level); beside
the bag <bag>.sweep-<n>.json/.csv/.md per sweep and the cumulative <bag>.json/.csv/.md.

The SweepDriver runs a sweep (`sweep_parameter`, default pole_length, over `sweep_values` or
`sweep_pole_lengths`: sweep_plan.resolve_sweep_values; `sweep_episodes`, `sweep_seed`): per level
it sets that parameter on the env node through its parameter service, resets the env through
`env/reset` with sweep_plan.level_seed(sweep_seed, level) and counts the first `sweep_episodes`
eval episodes from that reset on whose summary carries the level's value
(docs/reproducibility.md); afterwards the env gets its old value back (`restore_pole_length`).
The cumulative report is keyed by sweep_parameter too. Started by the Trigger service `eval/start_sweep` or
`sweep_autostart`; `exit_when_done` ends the node afterwards (exit code 1 if the sweep failed).

Everything runs on one single-threaded executor: service calls return futures whose
done-callbacks continue the sweep; no callback waits.
"""
from __future__ import annotations

import math
import os
import time
from pathlib import Path

from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

from rsrl_common.graph_checks import expect_one_publisher
from rsrl_common.parameters import (
    accept_integers_for_doubles,
    check_finite_in_range,
    declare,
    describe,
    start_up_value,
    validate_changes,
)
from rsrl_common.spin import request_exit, run
from rsrl_common.topics import ENV_STEP, RESET_SERVICE, RISK_REPORT
from rsrl_eval_node import report as reports
from rsrl_eval_node.env_services import EnvServiceClients
from rsrl_eval_node.recorder import RECORDED_TOPICS, Recorder, schema_name
from rsrl_eval_node.reporter import Reporter
from rsrl_eval_node.sweep_driver import CANCEL_SWEEP_SERVICE, SweepDriver
from rsrl_eval_node.sweep_plan import (
    POLE_LENGTH,
    check_parameter_name,
    check_sweep_lengths,
    check_sweep_values,
    resolve_sweep_values,
)
from rsrl_msgs.msg import RiskReport
from rsrl_msgs.srv import Reset

START_SWEEP_SERVICE = "eval/start_sweep"
# The recorder is not in the lockstep loop, so it can fall behind it (a starved core, an fsync).
# Its queue is deeper than the writers' (topics.STREAM_PUBLISH_QOS, KEEP_LAST 5,000): what DDS
# has delivered waits here until the recorder gets the CPU (bench/bench_recording.py --hog).
RECORD_QOS = QoSProfile(depth=10_000, reliability=ReliabilityPolicy.RELIABLE,
                        history=HistoryPolicy.KEEP_LAST)
DOUBLES = ("report_period", "env_timeout", "drain_timeout")
DOUBLE_ARRAYS = ("alphas", "sweep_pole_lengths", "sweep_values")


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


class EvalNode(Node):
    def __init__(self, **kwargs):
        super().__init__("rsrl_eval", **kwargs)
        self.report_timer = None
        self.reporter: Reporter | None = None
        self._declare_parameters()
        self._sweep_clients: dict[str, object] = {}   # the sweep's service clients, reused while names stay
        self.recorder = Recorder(self.get_logger(), on_summary=self.on_summary)
        self.subscriptions_made = []
        for entry in RECORDED_TOPICS:
            reader = getattr(self.recorder, entry.reader) if entry.reader else self.recorder.recorder_of(entry.topic)
            sub = self.create_subscription(entry.msg_type, entry.topic, reader, RECORD_QOS, raw=True)
            self.subscriptions_made.append(sub)
            self.recorder.channels[entry.topic] = (sub.topic_name, schema_name(entry.msg_type))
        expect_one_publisher(self, ENV_STEP, reader="the evaluator")  # two env nodes: say so
        self.report_pub = self.create_publisher(RiskReport, RISK_REPORT, 10)
        self.create_service(Trigger, START_SWEEP_SERVICE, self.on_start_sweep)
        self.create_service(Trigger, CANCEL_SWEEP_SERVICE, self.on_cancel_sweep)

        bag_dir = self.get_parameter("bag_dir").value
        try:
            self.bag = self.recorder.open(
                bag_dir, max_episodes=self.get_parameter("max_bag_episodes").value,
                max_bytes=self.get_parameter("max_bag_size_mb").value * 1024 * 1024,
                risk_report_topic=self.report_pub.topic_name,
                metadata={"node": self.get_fully_qualified_name(), "alphas": str(list(self.alphas))})
        except OSError as error:
            raise SystemExit(f"cannot create a bag in bag_dir {bag_dir!r}: {error}") from None
        self.reporter = Reporter(
            self.alphas, self.get_logger(), bag_path=self.bag.path, node_name=self.get_fully_qualified_name(),
            stream_counts=self.recorder.stream_counts, publish=self.publish_risk_report,
            stamp=lambda: self.get_clock().now().to_msg(),
            parameter=self.get_parameter("sweep_parameter").value, env_kind=lambda: self.recorder.env_kind)
        self.sweep = SweepDriver(
            self.get_logger(), start_timer=self.create_timer, cancel_timer=self.destroy_timer,
            now=lambda: self.get_clock().now().nanoseconds * 1e-9,
            env_timeout=lambda: self.get_parameter("env_timeout").value,
            exit_when_done=lambda: self.get_parameter("exit_when_done").value, request_exit=request_exit,
            started=self.reporter.sweep_started, level_done=self.reporter.level_done,
            sweep_done=self.reporter.sweep_done, sweep_failed=self.reporter.sweep_failed)
        self._start_report_timer()
        self.get_logger().info(
            f"recording to {self.bag.path}; reports beside it (.json .csv .md); alphas "
            f"{list(self.alphas)}; recording "
            + ", ".join(f"'{name}'" for name, _ in self.recorder.channels.values()))
        if self.get_parameter("sweep_autostart").value:
            ok, message = self.start_sweep()
            if ok:
                self.get_logger().info(f"sweep_autostart: {message}")
            else:
                self.get_logger().error(f"sweep_autostart: {message}")
                self.sweep.finish(failed=True)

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
        declare(self, "sweep_parameter", POLE_LENGTH, describe(
            "The env node's physical parameter a sweep sets (and the reports are keyed by), "
            "e.g. pole_length (CartPole, Acrobot), m (Pendulum's mass), pole_mass "
            "(InvertedPendulum); its values: sweep_values, or sweep_pole_lengths for pole_length. "
            "A change applies to the next sweep (and keys the cumulative report from then on)."))
        self._declare_double_array("sweep_values", [], describe(
            "Values of sweep_parameter, one sweep level each, in its SI unit (env_spec), e.g. "
            "[2.5, 5.0, 7.5, 10.0] for pole_mass [kg]; empty: sweep_pole_lengths gives the values "
            "(pole_length sweeps only). Setting both is refused at the sweep's start. A change "
            "applies to the next sweep.", constraints="finite, no value twice"))
        self._declare_double_array("sweep_pole_lengths", [], describe(
            "Pole lengths [m] of a sweep, e.g. [0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8]; empty: no "
            "sweep (unless sweep_values). The values of a sweep_parameter:=pole_length sweep, as "
            "before sweep_values; refused with another sweep_parameter or beside sweep_values. "
            "A change applies to the next sweep.",
            constraints="positive, no length twice"))
        declare(self, "sweep_episodes", 100, describe(
            "Evaluation episodes counted per sweep level (episodes that ran with that level's "
            "value). A change applies to the next sweep.", int_range=(1, 10_000_000)))
        declare(self, "sweep_seed", 0, describe(
            "Seed of the sweep: level n resets the env (env/reset) with seed "
            "sweep_plan.level_seed(sweep_seed, n), so each level's counted episodes are the same in "
            "every run. A change applies to the next sweep.", int_range=(0, 2**31 - 1)))
        declare(self, "restore_pole_length", True, describe(
            "After a sweep (done, failed or cancelled), set the env's swept parameter "
            "(sweep_parameter; pole_length by default, hence the name) back to the value it had "
            "before the sweep; false: the env keeps the sweep's last value."))
        declare(self, "drain_timeout", 5.0, describe(
            "At shutdown, at most this many seconds to record what is still queued, until every "
            "episode with a summary is complete; what is still missing then is listed as incomplete.",
            float_range=(0.0, 600.0)))
        declare(self, "env_node", "rsrl_env", describe(
            "Name of the env node whose sweep_parameter the sweep sets; relative names resolve in "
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
            "sweep_values": check_sweep_values,
            "sweep_parameter": check_parameter_name,
            "env_node": self._check_env_node,
            "env_timeout": lambda v: check_finite_in_range(v, 0.1, 3600.0, "s"),
            "drain_timeout": lambda v: check_finite_in_range(v, 0.0, 600.0, "s"),
        }, frozen={})
        self.add_post_set_parameters_callback(self.on_parameters_set)
        for name, check in (("alphas", check_alphas), ("sweep_pole_lengths", check_sweep_lengths),
                            ("sweep_values", check_sweep_values), ("sweep_parameter", check_parameter_name),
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
                if self.reporter is not None:
                    self.reporter.set_alphas(self.alphas)
            elif p.name == "report_period":
                self._start_report_timer()
            elif p.name == "sweep_parameter" and self.reporter is not None:
                self.reporter.set_parameter(p.value)

    def _start_report_timer(self):
        if self.report_timer is not None:
            self.destroy_timer(self.report_timer)
        self.report_timer = self.create_timer(self.get_parameter("report_period").value,
                                              self.on_report_timer)


    # --- callbacks ----------------------------------------------------------------------------
    def on_summary(self, summary: dict, key) -> None:
        """An EpisodeSummary the recorder took: counted in the report, then offered to the sweep."""
        counted = self.reporter.episode(summary, key)
        if counted is not None:
            self.sweep.episode(*counted)

    def on_report_timer(self):
        self.reporter.publish_if_changed()

    def publish_risk_report(self, msg: RiskReport) -> None:
        self.report_pub.publish(msg)
        self.recorder.write_risk_report(msg, topic=self.report_pub.topic_name)

    def on_start_sweep(self, request: Trigger.Request, response: Trigger.Response):
        response.success, response.message = self.start_sweep()
        # (rclpy refuses one call site logging at two severities, hence two calls)
        if response.success:
            self.get_logger().info(f"{START_SWEEP_SERVICE}: {response.message}")
        else:
            self.get_logger().warning(f"{START_SWEEP_SERVICE} refused: {response.message}")
        return response

    def on_cancel_sweep(self, request: Trigger.Request, response: Trigger.Response):
        response.success, response.message = self.sweep.cancel()
        return response

    # --- sweep --------------------------------------------------------------------------------
    def start_sweep(self) -> tuple[bool, str]:
        parameter = self.get_parameter("sweep_parameter").value
        sweep_values = list(self.get_parameter("sweep_values").value)
        values, reason = resolve_sweep_values(parameter, sweep_values,
                                              self.get_parameter("sweep_pole_lengths").value)
        if values is None:
            return False, reason
        return self.sweep.start(
            values, self.get_parameter("sweep_episodes").value,
            self.get_parameter("sweep_seed").value, self._env_services,
            restore=self.get_parameter("restore_pole_length").value,
            env_kind=self.recorder.env_kind, agent_mode=self.reporter.agent_mode,
            parameter=parameter, source="sweep_values" if sweep_values else "sweep_pole_lengths")

    def _env_services(self) -> EnvServiceClients:
        """The env node's services (env_node as it is now); the reset service is in its namespace."""
        env_node = self.get_parameter("env_node").value.rstrip("/")
        namespace = env_node.rsplit("/", 1)[0] if "/" in env_node else ""
        reset = (namespace + "/" if namespace or env_node.startswith("/") else "") + RESET_SERVICE
        return EnvServiceClients(self._client("set", SetParameters, env_node + "/set_parameters"),
                                 self._client("get", GetParameters, env_node + "/get_parameters"),
                                 self._client("reset", Reset, reset))

    def _client(self, role: str, srv_type, name: str):
        """A client of the service `name` (resolved here), reusing the last one of `role` if it is that one."""
        service = self.resolve_service_name(name)
        client = self._sweep_clients.get(role)
        if client is not None and client.service_name == service:
            return client
        if client is not None:
            self.destroy_client(client)
        self._sweep_clients[role] = self.create_client(srv_type, service)
        return self._sweep_clients[role]

    # --- shutdown -----------------------------------------------------------------------------
    def _drain(self, quiet_s: float = 0.05):
        """Record what is queued or in flight at the stop, so Ctrl-C or exit_when_done cuts no
        episode the bag has a summary of: the summary that ends a sweep can overtake the last
        steps of its episode, and a recorder under load is seconds behind the loop. Spins until
        no summary is held and `quiet_s` passed twice without a message, at most drain_timeout."""
        from rclpy.executors import SingleThreadedExecutor

        if self.report_timer is not None:
            self.destroy_timer(self.report_timer)  # a due timer would end the drain early
        self.report_timer = None
        executor = SingleThreadedExecutor(context=self.context)
        executor.add_node(self)
        deadline = time.monotonic() + self.get_parameter("drain_timeout").value
        idle = 0
        try:
            while (idle < 2 or len(self.recorder.pending_summaries)) and time.monotonic() < deadline:
                before = self.recorder.messages_received
                executor.spin_once(timeout_sec=quiet_s)
                idle = idle + 1 if self.recorder.messages_received == before else 0
        finally:
            executor.remove_node(self)
            executor.shutdown(timeout_sec=0.0)

    def on_shutdown(self):
        """Record the queued messages; list what is incomplete; final report published, written
        beside the bag and logged; then the bag is closed with its summary."""
        self.sweep.shutdown()   # also stops its wait timer, which would end the drain early
        try:
            self._drain()
        except Exception as error:  # the context may already be gone (e.g. ExternalShutdown)
            self.get_logger().warning(f"could not record the queued messages: {error}")
        try:
            incomplete = self.recorder.list_incomplete()
            self.reporter.publish()
            report, paths = self.reporter.write_final_files()
        finally:
            self.bag.close()
        parts = f" and {len(self.bag.parts) - 1} more part(s)" if len(self.bag.parts) > 1 else ""
        incomplete_text = (f"{len(incomplete)} incomplete episode(s): " + "; ".join(incomplete)
                           if incomplete else "every episode with a summary complete")
        seen, recorder = self.reporter.episodes_seen, self.recorder
        self.get_logger().info(
            f"closed {self.bag.path}{parts} ({self.bag.message_count} messages; "
            f"{seen['eval']} eval and {seen['train']} train episodes; "
            f"{incomplete_text}; dropped duplicates: {recorder.step_keys.dropped} steps, "
            f"{recorder.action_keys.dropped} actions); report in "
            f"{', '.join(str(p) for p in paths.values()) or '(not written)'}\n"
            + reports.to_markdown(report))


def main(args=None):
    raise SystemExit(run(EvalNode, args))


if __name__ == "__main__":
    main()
