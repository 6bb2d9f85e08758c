"""The ROS side of rsrl_gym: one client node speaking the env node's lockstep protocol.

`EnvLink` owns an rclpy context of its own (so it never touches the caller's `rclpy.init()`),
a node `rsrl_gym` in the namespace it is given, and one executor that it spins only while it
waits for an answer. Steps go out and come in as CDR bytes (rsrl_common.cdr), as the agent node
sends them. Optionally it starts the env node itself: in this process under the same executor
(`start_node=True`: a round trip never leaves the process), or as a child process
(`start_node="process"`, what `ros2 run rsrl_env_node env_node` starts).

Lockstep, per environment: the env publishes (episode e, step t); we answer with an action for
(e, t); the env then publishes (e, t + 1), or (e + 1, 0) if (e, t) ended the episode (its answer
is ignored: gymnasium's "next-step" autoreset). A reset through `env/reset` starts episode
e + 1 in every environment. If an action is lost, the env publishes (e, t) again after its
`resend_period`; we answer it again. If no expected message comes within `timeout` seconds, or
the env node we started exits, `EnvNodeError` says so instead of waiting forever.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import tempfile
import time
from typing import IO, Dict, Optional, Tuple

import numpy as np

from rsrl_common.cdr import time_fields

RESEND_AFTER = 0.5   # s: answer a repeated step again only this long after our answer (a lost action)


class EnvNodeError(RuntimeError):
    """The env node did not answer in time, exited, or is not the environment we expect."""


def _ros_value(value) -> str:
    """A parameter value as `-p name:=VALUE` text (ROS reads it as YAML)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list | tuple):
        return json.dumps([float(v) if isinstance(v, float) else v for v in value])
    return str(value)


def normalise_namespace(namespace: str) -> str:
    namespace = (namespace or "").strip()
    if not namespace or namespace == "/":
        return "/"
    return "/" + namespace.strip("/")


class EnvLink:
    """A lockstep client of one env node (num_envs environments in one message)."""

    def __init__(self, kind: str, num_envs: int = 1, namespace: str = "", start_node=False,
                 node_parameters: Optional[Dict] = None, timeout: float = 5.0, startup_timeout: float = 30.0,
                 executor: str = "events"):
        import rclpy
        from rclpy.signals import SignalHandlerOptions

        from rsrl_common.cdr import MessageCodec
        from rsrl_common.spin import make_executor
        from rsrl_common.topics import ACTION, ENV_STEP, RESET_SERVICE, STREAM_PUBLISH_QOS, STREAM_QOS
        from rsrl_msgs.msg import Action, EnvStep
        from rsrl_msgs.srv import Reset

        if start_node not in (False, True, "process"):
            raise ValueError(f"start_node must be False, True (in this process) or 'process', got {start_node!r}")
        if timeout <= 0:
            raise ValueError(f"timeout must be > 0 s, got {timeout}")
        from rsrl_common.env_spec import env_spec
        self.kind, self.num_envs, self.timeout = kind, int(num_envs), float(timeout)
        spec = env_spec(kind)
        # continuous kinds answer in Action.action_values [n x action size], discrete in Action.action
        self.continuous, self.action_size = spec.continuous_actions, spec.action_size
        self.namespace = normalise_namespace(namespace)
        self._Reset = Reset
        self.env_node = None          # the in-process EnvNode we started
        self.process: Optional[subprocess.Popen] = None
        self._log: Optional[IO[str]] = None
        self._closed = False
        self.context = rclpy.Context()
        # NO signal handlers: a Ctrl-C in the user's training loop stays a KeyboardInterrupt
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        try:
            self.node = rclpy.create_node("rsrl_gym", namespace=self.namespace, context=self.context)
            self.step_codec, self.action_codec = MessageCodec(EnvStep), MessageCodec(Action)
            self.action_fields: Dict = {"header.frame_id": "", "run_id": 0,
                                        "action": np.zeros(0, dtype=np.int32),
                                        "action_values": np.zeros(0, dtype=np.float32)}
            self.env_ids = np.arange(self.num_envs)
            self.step_topic = self.node.resolve_topic_name(ENV_STEP)
            self.subscription = self.node.create_subscription(EnvStep, ENV_STEP, self._on_step, STREAM_QOS, raw=True)
            self.publisher = self.node.create_publisher(Action, ACTION, STREAM_PUBLISH_QOS)
            self.reset_client = self.node.create_client(Reset, RESET_SERVICE)
            self.executor = make_executor(executor, self.context)
            self.executor.add_node(self.node)
            self.latest: Optional[Dict] = None     # the newest EnvStep (decoded, copied)
            self.matched: Optional[Dict] = None    # the message the current wait expects, once in
            self._expect: Optional[Tuple[np.ndarray, np.ndarray]] = None   # (episode [n], step [n]) awaited
            self._answered: Optional[Tuple[np.ndarray, np.ndarray, bytes, float]] = None   # our last answer
            self.received = 0
            params = dict(node_parameters or {})
            if start_node:
                params.setdefault("num_envs", self.num_envs)
                params.setdefault("env", kind)
                self._start_env_node(start_node, params, executor)
            self._wait_connected(startup_timeout)
        except BaseException:
            self.close()
            raise

    # --- starting and stopping ----------------------------------------------------------------
    def _start_env_node(self, how, params: Dict, executor: str) -> None:
        if how == "process":
            from ament_index_python.packages import get_package_prefix
            exe = os.path.join(get_package_prefix("rsrl_env_node"), "lib", "rsrl_env_node", "env_node")
            args = [exe, "--ros-args", "-r", f"__ns:={self.namespace}", "-p", f"executor:={executor}"]
            for name, value in params.items():
                args += ["-p", f"{name}:={_ros_value(value)}"]
            self._log = tempfile.TemporaryFile("w+")
            self.process = subprocess.Popen(args, stdout=self._log, stderr=subprocess.STDOUT, text=True,
                                            start_new_session=True)
            return
        from rclpy.parameter import Parameter

        from rsrl_env_node.node import EnvNode
        overrides = [Parameter(name, value=value) for name, value in params.items()]
        overrides.append(Parameter("executor", value=executor))
        self.env_node = EnvNode(context=self.context, namespace=self.namespace, parameter_overrides=overrides)
        self.executor.add_node(self.env_node)

    def _process_output(self) -> str:
        if self._log is None:
            return ""
        self._log.flush()
        self._log.seek(0)
        return self._log.read()[-2000:]

    def _check_process(self) -> None:
        if self.process is not None and self.process.poll() is not None:
            raise EnvNodeError(f"the env node this environment started exited with code "
                               f"{self.process.returncode}; its output:\n{self._process_output()}")

    def _wait_connected(self, timeout: float) -> None:
        """Until the env node's reset service, its step publisher and its action subscriber are
        matched with ours (a message published before that would be lost)."""
        deadline = time.monotonic() + timeout
        while True:
            ready = (self.reset_client.service_is_ready() and self.publisher.get_subscription_count() > 0
                     and self.subscription.get_publisher_count() > 0)
            if ready:
                return
            self._check_process()
            if time.monotonic() > deadline:
                raise EnvNodeError(
                    f"no env node found in namespace '{self.namespace}' within {timeout:g} s (reset service "
                    f"ready: {self.reset_client.service_is_ready()}, publishers of '{self.step_topic}': "
                    f"{self.subscription.get_publisher_count()}): start one (`ros2 run rsrl_env_node env_node "
                    f"--ros-args -r __ns:={self.namespace}`) or pass start_node=True")
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        """Stop what this link started and leave nothing running (idempotent)."""
        if self._closed:
            return
        self._closed = True
        import rclpy
        if self.process is not None and self.process.poll() is None:
            try:
                os.killpg(self.process.pid, signal.SIGINT)
                self.process.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(self.process.pid, signal.SIGKILL)
                self.process.wait(5)
            except ProcessLookupError:
                pass
        executor = getattr(self, "executor", None)
        if executor is not None:
            executor.shutdown()
        if self.env_node is not None:
            self.env_node.destroy_node()
        node = getattr(self, "node", None)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        if self._log is not None:
            self._log.close()

    # --- messages -----------------------------------------------------------------------------
    def _on_step(self, data: bytes) -> None:
        from rsrl_common.cdr import CdrError
        try:
            fields = self.step_codec.decode(data)
        except CdrError:
            return   # not ours to fix: the wait times out with a clear message if nothing else comes
        msg = {"episode": fields["episode"].astype(np.int64), "step": fields["step"].astype(np.int64),
               "observation": fields["observation"], "reward": fields["reward"].copy(),
               "terminated": fields["terminated"].copy(), "truncated": fields["truncated"].copy(),
               "pole_length": fields["pole_length"].copy(), "run_id": int(fields["run_id"]),
               "episode_seed": fields["episode_seed"].astype(np.uint64),
               "parameter_names": fields["parameter_names"],
               "parameter_values": fields["parameter_values"].copy(),
               "kind": fields["header.frame_id"], "observation_size": int(fields["observation_size"])}
        self.latest = msg
        self.received += 1
        if self._expect is not None and self._matches(msg, *self._expect):
            self.matched = msg
            return
        answered = self._answered
        if (answered is not None and time.monotonic() - answered[3] >= RESEND_AFTER
                and self._matches(msg, answered[0], answered[1])):
            self.publisher.publish(answered[2])   # the env re-sent the step we answered: our answer was lost
            self._answered = (answered[0], answered[1], answered[2], time.monotonic())

    @staticmethod
    def _matches(msg: Dict, episode: np.ndarray, step: np.ndarray) -> bool:
        return (len(msg["episode"]) == len(episode) and bool((msg["episode"] == episode).all())
                and bool((msg["step"] == step).all()))

    def _check_message(self, msg: Dict) -> None:
        if msg["kind"] and msg["kind"] != self.kind:
            raise EnvNodeError(f"the env node in '{self.namespace}' runs {msg['kind']}, this environment is "
                               f"{self.kind}")
        if len(msg["episode"]) != self.num_envs:
            raise EnvNodeError(f"the env node in '{self.namespace}' has {len(msg['episode'])} environment(s), "
                               f"this environment expects {self.num_envs}")

    def _wait(self, what: str) -> Dict:
        deadline = time.monotonic() + self.timeout
        while self.matched is None:
            self._check_process()
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                publishers = self.subscription.get_publisher_count()
                raise EnvNodeError(
                    f"no answer from the env node on '{self.step_topic}' within {self.timeout:g} s after {what} "
                    f"(publishers of that topic now: {publishers}; "
                    + ("the env node is gone)" if publishers == 0 else "it is there but went quiet)"))
            self.executor.spin_once(timeout_sec=min(remaining, 0.25))
        msg, self.matched, self._expect = self.matched, None, None
        self._check_message(msg)
        return msg

    def _expect_now(self, episode: np.ndarray, step: np.ndarray) -> None:
        self.matched = None
        self._expect = (episode, step)
        if self.latest is not None and self._matches(self.latest, episode, step):
            self.matched = self.latest

    def reset(self, seed: Optional[int] = None) -> Dict:
        """Start a new episode in every environment through `env/reset`; the step-0 message."""
        request = self._Reset.Request()
        request.use_seed = seed is not None
        request.seed = int(seed) if seed is not None else 0
        future = self.reset_client.call_async(request)
        deadline = time.monotonic() + self.timeout
        while not future.done():
            self._check_process()
            if time.monotonic() > deadline:
                self.reset_client.remove_pending_request(future)
                raise EnvNodeError(f"the env node's reset service in '{self.namespace}' did not answer within "
                                   f"{self.timeout:g} s (is the env node running?)")
            self.executor.spin_once(timeout_sec=0.05)
        response = future.result()
        if not response.success:
            raise ValueError(f"the env node refused the reset: {response.message}")
        # every environment's episode counter went up by one; environment 0's is in the response
        first = response.episode
        if self.latest is not None and len(self.latest["episode"]) == self.num_envs:
            episode = self.latest["episode"] - self.latest["episode"][0] + first
        else:
            episode = None
        self._answered = None
        if episode is None:   # nothing heard yet: any step-0 message of environment 0's new episode
            return self._wait_first(first)
        self._expect_now(episode, np.zeros(self.num_envs, dtype=np.int64))
        return self._wait("the reset")

    def _wait_first(self, first: int) -> Dict:
        deadline = time.monotonic() + self.timeout
        while True:
            msg = self.latest
            if msg is not None and int(msg["episode"][0]) == first and not msg["step"].any():
                self._check_message(msg)
                return msg
            self._check_process()
            if time.monotonic() > deadline:
                raise EnvNodeError(f"no step message on '{self.step_topic}' within {self.timeout:g} s after the reset")
            self.executor.spin_once(timeout_sec=0.05)

    def null_actions(self) -> np.ndarray:
        """Actions that answer an ended episode's last step (the env ignores them)."""
        if self.continuous:
            return np.zeros((self.num_envs, self.action_size), dtype=np.float32)
        return np.zeros(self.num_envs, dtype=np.int64)

    def step(self, current: Dict, actions: np.ndarray, what: str = "an action") -> Dict:
        """Answer `current` (the last message) with actions: integers [n] for a discrete kind,
        floats [n, action size] for a continuous one (sent as float32); the env's next message."""
        episode, step = current["episode"], current["step"]
        ending = current["terminated"] | current["truncated"]
        fields = self.action_fields
        fields["header.stamp.sec"], fields["header.stamp.nanosec"] = time_fields(self.node.get_clock())
        fields["env_id"] = self.env_ids
        fields["episode"], fields["step"] = episode, step
        if self.continuous:
            fields["action_values"] = np.asarray(actions, dtype=np.float32).reshape(-1)
        else:
            fields["action"] = np.asarray(actions)
        fields["run_id"] = current["run_id"]
        data = self.action_codec.encode(fields)
        self._expect_now(episode + ending, np.where(ending, 0, step + 1))
        self._answered = (episode, step, data, time.monotonic())
        self.publisher.publish(data)
        return self._wait(f"{what} for episode {int(episode[0])} step {int(step[0])}")
