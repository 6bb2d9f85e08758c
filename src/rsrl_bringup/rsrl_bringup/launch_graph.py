"""`rsrl launch`: start the rsrl node graph the way `ros2 run` would, stop it on Ctrl-C.

For setups without `ros2 launch`. Progress lines come from the agent's EpisodeSummary messages
(TrainingProgress), not from its log text. Each node is found like `ros2 run PKG EXE` finds it
(ament index -> <prefix>/lib/<pkg>/<exe>) and started with
`--ros-args -p name:=value ... [-r __ns:=NAMESPACE]`. Every output line of a child is prefixed
with its name. `rsrl launch train` exits when the agent has trained its episodes (the agent node
exits by itself at max_episodes), with the agent's exit code. With --one-process the env and
agent nodes run in one process (`rsrl_bringup env_agent`, in_one_process()). Ctrl-C (or SIGTERM)
stops every child: SIGINT to each, a grace period, then SIGKILL for stragglers -- no orphans.

The graph itself (which nodes, which parameters) is `train_graph()`, shared with the ROS 2
launch file share/rsrl_bringup/launch/train.launch.py.
"""
from __future__ import annotations

import argparse
import ctypes
import functools
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional

from rsrl_agent_node.algorithm_names import algorithm_names
from rsrl_common.env_spec import ENV_KINDS

# the agent node's algorithms, read from the algorithm files without importing torch (which
# `rsrl launch --help` must not wait for): the same list as rsrl_agent_node.algorithms.ALGORITHMS
ALGORITHMS = algorithm_names()
STOP_GRACE_SECONDS = 10.0


@dataclass
class NodeSpec:
    key: str                   # short name: prefixes its output, and `-p KEY:name:=value` targets it
    package: str
    executable: str
    name: str                  # the ROS node name (the node's default)
    parameters: Dict[str, object] = field(default_factory=dict)


def train_graph(env: str = "CartPole", algorithm: str = "r_reinforce", beta: float = 0.0,
                episodes: int = 500, seed: int = 0, max_episode_steps: int = 200,
                evaluate: bool = False, checkpoint_dir: str = "", tensorboard_dir: str = "") -> List[NodeSpec]:
    """The training graph: env (lockstep, one environment) + agent (+ evaluator)."""
    graph = [
        NodeSpec("env", "rsrl_env_node", "env_node", "rsrl_env", {
            "env": env, "seed": int(seed), "max_episode_steps": int(max_episode_steps),
            "num_envs": 1, "mode": "lockstep"}),
        NodeSpec("agent", "rsrl_agent_node", "agent_node", "rsrl_agent", {
            "env": env, "algorithm": algorithm, "beta": float(beta), "seed": int(seed),
            "mode": "train", "max_episodes": int(episodes), "after_training": "exit",
            "checkpoint_dir": checkpoint_dir, "log_every": max(1, int(episodes) // 20)}),
    ]
    if tensorboard_dir:   # the agent writes TensorBoard curves there (docs/training_metrics.md)
        graph[1].parameters["tensorboard_dir"] = tensorboard_dir
    if evaluate:
        graph.append(NodeSpec("eval", "rsrl_eval_node", "eval_node", "rsrl_eval", {}))
    return graph


ONE_PROCESS_KEY = "env+agent"


def in_one_process(graph: List[NodeSpec]) -> List[NodeSpec]:
    """The graph with its env and agent nodes in one process (`ros2 run rsrl_bringup env_agent`):
    the same two nodes, each parameter given to its node as `-p rsrl_env:name:=value` /
    `-p rsrl_agent:name:=value`. Apply -p overrides (apply_overrides) before this."""
    by_key = {spec.key: spec for spec in graph}
    pair = [by_key["env"], by_key["agent"]]
    merged = NodeSpec(ONE_PROCESS_KEY, "rsrl_bringup", "env_agent", "+".join(s.name for s in pair),
                      {f"{spec.name}:{name}": value for spec in pair for name, value in spec.parameters.items()})
    return [merged] + [spec for spec in graph if spec.key not in ("env", "agent")]


def finishes_graph(spec: NodeSpec) -> bool:
    """An evaluator told to exit when its sweep is done (exit_when_done) ends the graph when it
    exits: its code is the graph's (0 after a complete sweep, 1 if the sweep failed)."""
    value = spec.parameters.get("exit_when_done", False)
    return spec.key == "eval" and (value is True or str(value).strip().lower() in ("true", "1", "yes", "on"))


def agent_key(graph: List[NodeSpec]) -> str:
    """The key of the process the agent runs in."""
    return ONE_PROCESS_KEY if any(spec.key == ONE_PROCESS_KEY for spec in graph) else "agent"


def ros_value(value) -> str:
    """A parameter value as `-p name:=VALUE` text (ROS reads it as YAML)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str) and value == "":
        return "''"
    return str(value)


def executable_path(package: str, executable: str) -> str:
    """`ros2 run`'s lookup: <prefix of package in the ament index>/lib/<package>/<executable>."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    try:
        prefix = get_package_prefix(package)
    except PackageNotFoundError:
        raise SystemExit(f"package {package!r} not found in the ament index (AMENT_PREFIX_PATH): "
                         "is the workspace built and `source env.sh` done?") from None
    path = os.path.join(prefix, "lib", package, executable)
    if not (os.path.isfile(path) and os.access(path, os.X_OK)):
        raise SystemExit(f"{path} is not an executable: is the workspace built?")
    return path


def command_line(spec: NodeSpec, namespace: str = "") -> List[str]:
    args = [executable_path(spec.package, spec.executable), "--ros-args"]
    for name, value in spec.parameters.items():
        args += ["-p", f"{name}:={ros_value(value)}"]
    if namespace:
        args += ["-r", f"__ns:={namespace}"]
    return args


# `-p NODE:name:=value`: a parameter rule for one node (rsrl launch/demo: NODE is a graph key;
# env_agent: a node name)
NODE_PARAMETER_RULE = re.compile(r"([A-Za-z_]\w*):([A-Za-z_][\w.]*):=(.*)", re.S)


def apply_overrides(graph: List[NodeSpec], overrides: List[str]) -> None:
    """`-p KEY:name:=value` (value kept as text: ROS parses it) onto the graph's nodes."""
    keys = {spec.key: spec for spec in graph}
    for text in overrides:
        match = NODE_PARAMETER_RULE.fullmatch(text)
        if not match:
            raise SystemExit(f"-p {text!r}: expected NODE:name:=value, NODE one of {sorted(keys)}")
        key, name, value = match.groups()
        if key not in keys:
            raise SystemExit(f"-p {text!r}: no node {key!r} in this graph (nodes: {sorted(keys)})")
        keys[key].parameters[name] = _Raw(value)


class _Raw(str):
    """An override given on the command line: passed to ROS verbatim."""


def _child_environment() -> Dict[str, str]:
    env = os.environ.copy()
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")  # DDS stays on this machine
    env["PYTHONUNBUFFERED"] = "1"
    return env


_LIBC = ctypes.CDLL(None, use_errno=True)   # loaded here: the child must not load libraries
_PR_SET_PDEATHSIG = 1                         # prctl(2), <linux/prctl.h>


def _child_setup(launcher_pid: int) -> None:  # runs in the child between fork and exec
    os.setpgid(0, 0)          # its own process group: a terminal Ctrl-C reaches only the launcher,
    signal.signal(signal.SIGINT, signal.SIG_DFL)   # which forwards it (even if we run in background)
    # A launcher that dies without stopping its nodes (SIGKILL, OOM killer) must not leave them
    # running in their own process groups: the kernel sends them SIGTERM (a clean stop) instead.
    _LIBC.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    if os.getppid() != launcher_pid:   # the launcher died before prctl took effect
        os.kill(os.getpid(), signal.SIGTERM)


class Child:
    def __init__(self, spec: NodeSpec, args: List[str], env: Dict[str, str]):
        self.spec = spec
        self.popen = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                      stderr=subprocess.STDOUT, env=env,
                                      preexec_fn=functools.partial(_child_setup, os.getpid()))
        self.thread: Optional[threading.Thread] = None

    def alive(self) -> bool:
        return self.popen.poll() is None

    def signal(self, signum) -> None:
        if self.alive():
            try:
                os.killpg(self.popen.pid, signum)
            except ProcessLookupError:
                pass


class TrainingProgress:
    """Training progress read from the agent's EpisodeSummary messages (data, not its log text):
    a line every `every` training episodes with the mean return of the last `window`."""

    def __init__(self, namespace: str, episodes: int, say, window: int = 20):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        from rsrl_common.topics import EPISODE_SUMMARY, STREAM_QOS
        from rsrl_msgs.msg import EpisodeSummary

        self.episodes, self.say = episodes, say
        self.every = max(1, episodes // 20)
        self.returns: deque = deque(maxlen=window)
        self.latest = 0               # training episodes reported by the agent so far
        self.context = rclpy.Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("rsrl_launch_progress", namespace=namespace or "/",
                                      context=self.context)
        self.node.create_subscription(EpisodeSummary, EPISODE_SUMMARY, self.on_summary, STREAM_QOS)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def on_summary(self, msg) -> None:
        if msg.mode != "train":
            return
        self.returns.append(msg.episode_return)
        self.latest = n = int(msg.training_episodes)
        if n % self.every == 0 or n == self.episodes:
            mean = sum(self.returns) / len(self.returns)
            self.say(f"[rsrl] training {n}/{self.episodes} episodes ({100.0 * n / self.episodes:.0f}%), "
                     f"mean return {mean:.1f}")

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()
        self.context.try_shutdown()
        self.thread.join(2.0)


class Launcher:
    def __init__(self, graph: List[NodeSpec], namespace: str = "", episodes: Optional[int] = None,
                 out=sys.stdout, echo=None, log_path=None):
        """echo(key, line) -> bool filters which child lines are shown (default: all);
        log_path, if given, receives every child line."""
        self.graph, self.namespace, self.episodes, self.out = graph, namespace, episodes, out
        self.echo = echo
        self.log = open(log_path, "a", buffering=1) if log_path else None
        self.children: List[Child] = []
        self.progress: Optional[TrainingProgress] = None
        self._lock = threading.Lock()
        width = max(len(s.key) for s in graph)
        self._prefix = {s.key: f"[{s.key}]".ljust(width + 3) for s in graph}

    def say(self, text: str) -> None:
        with self._lock:
            self.out.write(text + "\n")
            self.out.flush()

    def _pump(self, child: Child) -> None:
        prefix = self._prefix[child.spec.key]
        for raw in iter(child.popen.stdout.readline, b""):
            line = raw.decode(errors="replace").rstrip("\n")
            if self.log is not None:
                with self._lock:
                    self.log.write(prefix + line + "\n")
            if self.echo is None or self.echo(child.spec.key, line):
                self.say(prefix + line)
        child.popen.stdout.close()

    def start(self) -> None:
        env = _child_environment()
        commands = [(spec, command_line(spec, self.namespace)) for spec in self.graph]
        for spec, args in commands:   # all forks before any reader thread exists
            self.say(f"[rsrl] starting {spec.key}: {' '.join(args)}")
            self.children.append(Child(spec, args, env))
        for child in self.children:
            child.thread = threading.Thread(target=self._pump, args=(child,), daemon=True)
            child.thread.start()
        if self.episodes:   # after the forks: rclpy starts threads of its own
            self.progress = TrainingProgress(self.namespace, self.episodes, self.say)

    def wait(self, until_key: str = "agent", give_up: Callable[[], Optional[str]] = lambda: None) -> int:
        """Block until the `until_key` child (or another that ends the graph by design, see
        finishes_graph) exits (its code), another child dies (1), or give_up() returns a reason (1)."""
        while True:
            reason = give_up()
            if reason is not None:
                self.say(f"[rsrl] {reason}; stopping the graph")
                return 1
            for child in self.children:
                code = child.popen.poll()
                if code is None:
                    continue
                if child.spec.key == until_key or finishes_graph(child.spec):
                    self.say(f"[rsrl] {child.spec.key} finished with exit code {code}")
                    return code
                self.say(f"[rsrl] {child.spec.key} exited unexpectedly with code {code}; stopping the graph")
                return 1 if code == 0 else code
            time.sleep(0.1)

    def stop(self, grace: float = STOP_GRACE_SECONDS) -> None:
        """SIGINT to every live child, wait up to `grace` s, SIGKILL the rest."""
        for child in self.children:
            child.signal(signal.SIGINT)
        deadline = time.monotonic() + grace
        for child in self.children:
            try:
                child.popen.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                self.say(f"[rsrl] {child.spec.key} did not stop within {grace:g} s: SIGKILL")
                child.signal(signal.SIGKILL)
                child.popen.wait()
        for child in self.children:
            if child.thread is not None:
                child.thread.join(2.0)
        if self.progress is not None:
            self.progress.close()
            self.progress = None
        if self.log is not None:
            self.log.close()
            self.log = None


def add_arguments(parser) -> None:
    parser.add_argument("graph", choices=["train"], help="which graph to start (train: env + agent [+ eval])")
    parser.add_argument("--env", choices=ENV_KINDS, default="CartPole", help="environment")
    parser.add_argument("--algorithm", choices=ALGORITHMS, default="r_reinforce", help="learning algorithm")
    parser.add_argument("--beta", type=float, default=0.0, help="risk parameter (0 = risk-neutral)")
    parser.add_argument("--episodes", type=int, default=500, help="training episodes, then the graph stops")
    parser.add_argument("--namespace", default="", help="run the whole graph under this namespace, e.g. /run1")
    parser.add_argument("--seed", type=int, default=0, help="seed of the env and the agent")
    parser.add_argument("--max-episode-steps", type=int, default=200, help="episode cap (paper: 200)")
    parser.add_argument("--eval", dest="evaluate", action=argparse.BooleanOptionalAction, default=False,
                        help="also start the evaluator node")
    parser.add_argument("--checkpoint-dir", default="", help="agent checkpoints (resume on restart)")
    parser.add_argument("--tensorboard", metavar="DIR", default="",
                        help="the agent writes TensorBoard curves of its training to DIR "
                             "(`tensorboard --logdir DIR`; agent parameter tensorboard_dir)")
    parser.add_argument("--one-process", action="store_true",
                        help="run the env and agent nodes in one process (rsrl_bringup env_agent): the same "
                             "nodes and topics, a faster lockstep loop")
    parser.add_argument("-p", dest="overrides", action="append", default=[], metavar="NODE:name:=value",
                        help="set a parameter of one node (NODE: env, agent, eval), e.g. -p agent:lr_actor:=0.005")
    parser.add_argument("--print", dest="print_only", action="store_true",
                        help="print the commands and exit without starting anything")


def main(args) -> int:
    if args.episodes < 1:
        raise SystemExit("--episodes must be >= 1")
    if args.namespace and not re.fullmatch(r"(/[A-Za-z_][A-Za-z0-9_]*)+", args.namespace):
        raise SystemExit(f"--namespace {args.namespace!r}: expected an absolute ROS namespace such as /run1")
    graph = train_graph(env=args.env, algorithm=args.algorithm, beta=args.beta, episodes=args.episodes,
                        seed=args.seed, max_episode_steps=args.max_episode_steps,
                        evaluate=args.evaluate, checkpoint_dir=args.checkpoint_dir,
                        tensorboard_dir=os.path.abspath(args.tensorboard) if args.tensorboard else "")
    apply_overrides(graph, args.overrides)
    if args.one_process:
        graph = in_one_process(graph)
    if args.print_only:
        for spec in graph:
            print(" ".join(command_line(spec, args.namespace)))
        return 0
    launcher = Launcher(graph, args.namespace, episodes=args.episodes)
    # Ctrl-C / SIGTERM -> KeyboardInterrupt, even if we were started with SIGINT ignored (background)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    previous = signal.signal(signal.SIGTERM, _raise_keyboard_interrupt)
    code = 130
    try:
        launcher.start()
        code = launcher.wait(agent_key(graph))
    except KeyboardInterrupt:
        launcher.say("[rsrl] interrupted: stopping every node")
        code = 130
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)   # a second Ctrl-C must not orphan children
        launcher.stop()
        signal.signal(signal.SIGTERM, previous)
        signal.signal(signal.SIGINT, signal.default_int_handler)
    launcher.say(f"[rsrl] all nodes stopped; exit code {code}")
    return code


def _raise_keyboard_interrupt(signum, frame):
    raise KeyboardInterrupt
