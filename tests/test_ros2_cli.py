"""The nodes driven with the real `ros2` command line, typed as a user types it.

`ros2 run` starts each node, `ros2 param set/get/describe/dump/load` changes and reads their
parameters, `ros2 topic echo/hz` and `ros2 service call` use their topics and services, and
`ros2 launch rsrl_bringup train.launch.py` trains and ends when the agent exits. Ctrl-C is a
SIGINT to the process group, with the child's SIGINT reset to the default handler (a background
job of a non-interactive shell would otherwise inherit it ignored).

`make setup` installs `ros2` (scripts/setup.sh). Without it these tests fail in CI and are
skipped elsewhere, with that reason.
"""
from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest

from rsrl_agent_node.algorithm_names import algorithm_names

pytestmark = pytest.mark.ros

ROS2 = shutil.which("ros2")
if ROS2 is None:
    if os.environ.get("CI"):
        raise RuntimeError("CI must have the ros2 command line: `make setup` did not install it")
    pytest.skip("no `ros2` command (make setup found no source for ros2cli; see README)",
                allow_module_level=True)

REPO = Path(__file__).resolve().parents[1]
SHORT_EPISODES = "max_episode_steps:=20"


def _default_sigint():
    signal.signal(signal.SIGINT, signal.SIG_DFL)


class Typed:
    """A command started as a user would (own process group, SIGINT at its default)."""

    def __init__(self, args: list[str], log: Path):
        self.args, self.log_path = args, log
        self._log = open(log, "wb")
        self.popen = subprocess.Popen(args, stdout=self._log, stderr=subprocess.STDOUT,
                                      stdin=subprocess.DEVNULL, start_new_session=True,
                                      preexec_fn=_default_sigint)

    @property
    def output(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def wait_for_output(self, pattern: str, timeout: float) -> re.Match:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            found = re.search(pattern, self.output)
            if found:
                return found
            if self.popen.poll() is not None:
                break
            time.sleep(0.1)
        raise AssertionError(f"no {pattern!r} from {' '.join(self.args)}:\n{self.output[-3000:]}")

    def ctrl_c(self, timeout: float = 20.0) -> int:
        """SIGINT to the process group, as Ctrl-C in a terminal; SIGKILL if it hangs (a failure)."""
        if self.popen.poll() is None:
            os.killpg(self.popen.pid, signal.SIGINT)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.popen.pid, signal.SIGKILL)
                self.popen.wait(5)
                raise AssertionError(f"{' '.join(self.args)} ignored Ctrl-C:\n{self.output[-3000:]}") from None
        self._log.close()
        return self.popen.returncode


def ros2(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    """One `ros2 ...` command; its stdout and stderr together in .stdout."""
    return subprocess.run([ROS2, *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                          stdin=subprocess.DEVNULL, text=True, timeout=timeout)


def param_set(node: str, name: str, *value: str) -> str:
    return ros2("param", "set", node, name, *value).stdout.strip()


def param_get(node: str, name: str) -> str:
    return ros2("param", "get", node, name).stdout.strip()


def wait_for_nodes(*names: str, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    listed = ""
    while time.monotonic() < deadline:
        listed = ros2("node", "list").stdout
        if all(name in listed.split() for name in names):
            return
        time.sleep(0.5)
    raise AssertionError(f"nodes {names} not in `ros2 node list` after {timeout}s: {listed!r}")


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    """env + agent (training) + evaluator, each started with `ros2 run`, stopped with Ctrl-C."""
    tmp = tmp_path_factory.mktemp("ros2_cli")
    ros2("daemon", "stop")        # a daemon of an earlier session may hold a stale graph
    ros2("daemon", "start")
    nodes = {
        "env": Typed([ROS2, "run", "rsrl_env_node", "env_node", "--ros-args",
                      "-p", "max_episode_steps:=20", "-p", "resend_period:=0.2"], tmp / "env.log"),
        "agent": Typed([ROS2, "run", "rsrl_agent_node", "agent_node", "--ros-args",
                        "-p", "log_every:=1"], tmp / "agent.log"),
        "eval": Typed([ROS2, "run", "rsrl_eval_node", "eval_node", "--ros-args",
                       "-p", f"bag_dir:={tmp / 'bags'}", "-p", "sweep_episodes:=100000"], tmp / "eval.log"),
    }
    try:
        wait_for_nodes("/rsrl_env", "/rsrl_agent", "/rsrl_eval")
        nodes["agent"].wait_for_output(r"train episode 1:", timeout=60)
        yield nodes
    finally:
        codes = {key: node.ctrl_c() for key, node in nodes.items()}
        ros2("daemon", "stop")
    # Ctrl-C stopped every node cleanly: exit 0, its shutdown summary, no traceback
    for key, node in nodes.items():
        assert codes[key] == 0, f"{key} exited {codes[key]}:\n{node.output[-2000:]}"
        last_words = {"env": "shutting down after", "agent": "shutting down:", "eval": "closed "}[key]
        assert last_words in node.output, node.output[-2000:]
        assert "Traceback" not in node.output, node.output[-3000:]


def test_ros2_run_starts_each_node(graph):
    listed = ros2("node", "list").stdout.split()
    assert {"/rsrl_env", "/rsrl_agent", "/rsrl_eval"} <= set(listed)
    assert "CartPole x1, lockstep" in graph["env"].output
    assert "listening on '/env/step'" in graph["agent"].output


def test_pole_length_set_get_and_refusals(graph):
    assert param_set("/rsrl_env", "pole_length", "0.7") == "Set parameter successful"
    assert param_get("/rsrl_env", "pole_length") == "Double value is: 0.7"
    assert param_set("/rsrl_env", "pole_length", "1") == "Set parameter successful"  # an INTEGER
    assert param_get("/rsrl_env", "pole_length") == "Double value is: 1.0"
    refused = {
        "-1": "out of range", "0.0": "out of range", ".nan": "value: nan", ".inf": "value: inf",
        "abc": "expected 'Type.DOUBLE' got 'Type.STRING'",
        "1e9": "got 'Type.STRING'",           # YAML 1.1 reads 1e9 and 1.0e9 as strings
        "1.0e+9": "out of range", "true": "got 'Type.BOOL'",
    }
    for value, reason in refused.items():
        answer = param_set("/rsrl_env", "pole_length", value)
        assert answer.startswith("Setting parameter failed") and reason in answer, (value, answer)
    answer = param_set("/rsrl_env", "pole_length", "--", "-.inf")
    assert answer.startswith("Setting parameter failed") and "value: -inf" in answer, answer
    assert param_get("/rsrl_env", "pole_length") == "Double value is: 1.0"   # kept throughout
    graph["env"].wait_for_output(r"pole_length 1 m from the next episode on", timeout=10)


def test_describe_shows_ranges_and_read_only_on_every_node(graph):
    described = ros2("param", "describe", "/rsrl_env", "pole_length").stdout
    assert "Type: double" in described and "Min value: 0.05" in described and "Max value: 5.0" in described
    assert "Read only" not in described
    for node, names in (("/rsrl_env", ["env", "num_envs", "seed", "max_episode_steps", "mode"]),
                        ("/rsrl_agent", ["algorithm", "beta", "gamma", "lr_actor", "hidden", "critic_hidden", "seed",
                                         "env", "max_episodes", "checkpoint_dir"]),
                        ("/rsrl_eval", ["sweep_autostart"])):
        described = ros2("param", "describe", node, *names).stdout
        for name, block in zip(names, described.split("Parameter name: ")[1:]):
            assert block.startswith(name) and "Read only: true" in block, (node, block)
    answer = param_set("/rsrl_agent", "max_episodes", "100")
    assert answer == "Setting parameter failed: Trying to set a read-only parameter: max_episodes.", answer
    answer = param_set("/rsrl_env", "num_envs", "3")
    assert "read-only parameter: num_envs" in answer, answer
    assert param_get("/rsrl_agent", "max_episodes") == "Integer value is: 0"


def test_setting_the_current_value_is_a_no_op(graph):
    assert param_set("/rsrl_agent", "mode", "train") == "Set parameter successful"
    assert param_set("/rsrl_agent", "after_training", "exit") == "Set parameter successful"
    assert "partial episode abandoned" not in graph["agent"].output
    assert param_set("/rsrl_env", "resend_period", "0.2") == "Set parameter successful"


def test_dump_then_load_restores_every_changeable_parameter(graph, tmp_path):
    # sets what it checks, so it does not depend on the tests before it
    assert param_set("/rsrl_env", "pole_length", "0.9") == "Set parameter successful"
    assert param_set("/rsrl_env", "rate_hz", "25") == "Set parameter successful"
    dump = ros2("param", "dump", "/rsrl_env").stdout
    assert "rate_hz: 25.0" in dump and "pole_length: 0.9" in dump, dump
    path = tmp_path / "env.yaml"
    path.write_text(dump)
    assert param_set("/rsrl_env", "rate_hz", "50") == "Set parameter successful"
    loaded = ros2("param", "load", "/rsrl_env", str(path)).stdout
    for name in ("pole_length", "pole_length_range", "rate_hz", "resend_period"):
        assert f"Set parameter {name} successful" in loaded, loaded
    # the fixed ones are refused by rclpy as read-only, as on any ROS node
    assert "Set parameter num_envs failed: Trying to set a read-only parameter: num_envs." in loaded
    assert param_get("/rsrl_env", "rate_hz") == "Double value is: 25.0"


def test_length_range_takes_integer_arrays_and_blocks_pole_length(graph):
    assert param_set("/rsrl_env", "pole_length_range", "[0, 0]") == "Set parameter successful"
    assert param_set("/rsrl_env", "pole_length_range", "[1, 2]") == "Set parameter successful"
    assert param_get("/rsrl_env", "pole_length_range") == "Double values are: [1.0, 2.0]"
    answer = param_set("/rsrl_env", "pole_length", "0.7")
    assert answer.startswith("Setting parameter failed: pole_length would be ignored: "
                             "pole_length_range [1.0, 2.0] m"), answer
    answer = param_set("/rsrl_env", "pole_length_range", "[0.9, 0.3]")
    assert "low 0.9 m is above high 0.3 m" in answer, answer
    assert param_set("/rsrl_env", "pole_length_range", "[0, 0]") == "Set parameter successful"
    assert param_set("/rsrl_env", "pole_length", "0.5") == "Set parameter successful"


def test_topic_echo_once_and_hz_on_the_step_topic(graph):
    echoed = ros2("topic", "echo", "--once", "/env/step").stdout
    assert "frame_id: CartPole" in echoed and "observation_size: 4" in echoed, echoed
    hz = subprocess.run(["timeout", "-s", "INT", "6", ROS2, "topic", "hz", "/env/step"],
                        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                        preexec_fn=_default_sigint).stdout
    rates = [float(r) for r in re.findall(r"average rate: ([\d.]+)", hz)]
    assert rates and rates[-1] > 1.0, hz    # the training loop steps far faster than 1 Hz


def test_service_call_reset(graph):
    answer = ros2("service", "call", "/env/reset", "rsrl_msgs/srv/Reset",
                  "{use_seed: true, seed: 3}").stdout
    assert "success=True" in answer and "with seed 3" in answer, answer
    answer = ros2("service", "call", "/env/reset", "rsrl_msgs/srv/Reset",
                  "{use_seed: true, seed: -1}").stdout
    assert "success=False" in answer and "seed must be in [0, 2^31)" in answer, answer


def test_start_sweep_needs_eval_mode_valid_lengths_and_can_be_cancelled(graph):
    call = ("service", "call", "/eval/start_sweep", "std_srvs/srv/Trigger")
    assert param_set("/rsrl_eval", "sweep_pole_lengths", "[0.4, 0.6]") == "Set parameter successful"
    answer = ros2(*call).stdout
    assert "success=False" in answer and "the agent is training" in answer, answer
    assert param_set("/rsrl_agent", "mode", "eval") == "Set parameter successful"
    assert param_set("/rsrl_eval", "sweep_pole_lengths", "[10.0]") == "Set parameter successful"
    answer = ros2(*call).stdout
    assert "success=False" in answer and "10.0 m is outside the valid CartPole range [0.05, 5.0] m" \
        in answer, answer
    assert param_set("/rsrl_eval", "sweep_pole_lengths", "[0.4, 0.6]") == "Set parameter successful"
    deadline = time.monotonic() + 30
    answer = ros2(*call).stdout
    while "agent is training" in answer and time.monotonic() < deadline:
        time.sleep(0.5)   # until the evaluator has seen an episode of the agent in eval mode
        answer = ros2(*call).stdout
    assert "success=True" in answer and "sweep over 2 pole lengths" in answer, answer
    answer = ros2("service", "call", "/eval/cancel_sweep", "std_srvs/srv/Trigger").stdout
    assert "success=True" in answer and "sweep cancelled" in answer, answer
    answer = ros2("service", "call", "/eval/cancel_sweep", "std_srvs/srv/Trigger").stdout
    assert "success=False" in answer and "no sweep is running" in answer, answer
    assert param_set("/rsrl_agent", "mode", "train") == "Set parameter successful"


def test_kind_mismatch_is_reported_once(tmp_path):
    """An Acrobot agent listening to a CartPole env (in a namespace of their own) is told once."""
    namespace = "/mismatch"
    env = Typed([ROS2, "run", "rsrl_env_node", "env_node", "--ros-args", "-r", f"__ns:={namespace}",
                 "-p", "resend_period:=0.1"], tmp_path / "env.log")
    agent = Typed([ROS2, "run", "rsrl_agent_node", "agent_node", "--ros-args", "-r", f"__ns:={namespace}",
                   "-p", "env:=Acrobot"], tmp_path / "agent.log")
    try:
        agent.wait_for_output(r"the env node runs CartPole, this agent acts in Acrobot", timeout=60)
        time.sleep(1.5)   # >= 10 resends of the unanswered step
    finally:
        assert agent.ctrl_c() == 0 and env.ctrl_c() == 0
    assert agent.output.count("this agent acts in Acrobot") == 1, agent.output
    summary = re.search(r"messages from another environment kind: (\d+)", agent.output)
    assert summary and int(summary.group(1)) >= 5, agent.output[-1500:]
    assert "malformed" not in agent.output.split("shutting down")[0]


@pytest.mark.parametrize("executor", ["single", "events"])
def test_training_and_parameters_under_either_executor(tmp_path, executor):
    """The nodes' `executor` parameter: training goes on over topics, `ros2 param` is answered
    (the parameter services are spun by the same executor) and Ctrl-C ends both nodes with 0."""
    namespace = f"/executor_{executor}"
    common = ["--ros-args", "-r", f"__ns:={namespace}", "-p", f"executor:={executor}"]
    env = Typed([ROS2, "run", "rsrl_env_node", "env_node", *common, "-p", SHORT_EPISODES],
                tmp_path / "env.log")
    agent = Typed([ROS2, "run", "rsrl_agent_node", "agent_node", *common, "-p", "log_every:=1"],
                  tmp_path / "agent.log")
    try:
        agent.wait_for_output(r"train episode 5:", timeout=90)
        assert param_get(f"{namespace}/rsrl_env", "executor") == f"String value is: {executor}"
        assert param_set(f"{namespace}/rsrl_env", "pole_length", "0.7") == "Set parameter successful"
        assert "read-only parameter: executor" in param_set(f"{namespace}/rsrl_agent", "executor", "single")
        agent.wait_for_output(r"train episode 8:", timeout=60)   # still training after the calls
    finally:
        codes = [agent.ctrl_c(), env.ctrl_c()]
    assert codes == [0, 0], agent.output[-2000:] + env.output[-2000:]
    assert "pole_length 0.7 m from the next episode on" in env.output
    for out in (agent.output, env.output):
        assert "shutting down" in out and "Traceback" not in out and "terminate called" not in out, out[-2000:]


def test_env_and_agent_in_one_process(tmp_path):
    """`ros2 run rsrl_bringup env_agent`: the two nodes in one process, each with its own parameters
    (`-p NODE:name:=value`, under a namespace too) and its own `ros2 param` services; Ctrl-C ends both."""
    namespace = "/one_process"
    pair = Typed([ROS2, "run", "rsrl_bringup", "env_agent", "--ros-args", "-r", f"__ns:={namespace}",
                  "-p", "seed:=3", "-p", "rsrl_env:num_envs:=2", "-p", f"rsrl_env:{SHORT_EPISODES}",
                  "-p", "rsrl_agent:mode:=eval"], tmp_path / "pair.log")
    env, agent = f"{namespace}/rsrl_env", f"{namespace}/rsrl_agent"
    try:
        pair.wait_for_output(r"mode eval; fresh weights", timeout=90)
        wait_for_nodes(env, agent)
        assert param_get(env, "num_envs") == "Integer value is: 2"
        assert param_get(env, "mode") == "String value is: lockstep"     # `mode` went to the agent only
        assert param_get(agent, "mode") == "String value is: eval"
        assert param_get(env, "seed") == param_get(agent, "seed") == "Integer value is: 3"   # to both
        refused = param_set(env, "pole_length", "9")
        assert refused.startswith("Setting parameter failed") and "out of range" in refused, refused
        assert param_get(env, "pole_length") == "Double value is: 0.5"
        assert param_set(env, "pole_length", "0.7") == "Set parameter successful"
        pair.wait_for_output(r"pole_length 0.7 m from the next episode on", timeout=10)
        step = ros2("topic", "echo", "--once", f"{namespace}/env/step").stdout
        assert "pole_length:\n- 0.7\n- 0.7" in step, step[-1500:]   # the loop runs on, with the new length
    finally:
        code = pair.ctrl_c()
    out = pair.output
    assert code == 0, out[-3000:]
    assert re.search(r"rsrl_agent\]: shutting down: 0 training episodes.*published: [1-9]\d* action entries", out), out[-2000:]
    assert re.search(r"rsrl_env\]: shutting down after [1-9]\d* steps.*dropped actions: none", out), out[-2000:]
    assert "Traceback" not in out and "FATAL" not in out, out[-3000:]


@pytest.mark.parametrize("package, executable, parameters, message", [
    ("rsrl_env_node", "env_node", ["num_envs:=0"], "error: parameter num_envs must be within [1, 4096], got 0"),
    ("rsrl_env_node", "env_node", ["pole_length:=abc"], "error: parameter pole_length must be a number, got 'abc'"),
    ("rsrl_env_node", "env_node", ["env:=Acrobot", "pole_length:=4.0"],
     "error: parameter pole_length must be within [0.2, 3], got 4.0"),
    ("rsrl_env_node", "env_node", ["mode:=fast"],
     "error: parameter mode must be one of ['lockstep', 'realtime'], got 'fast'"),
    ("rsrl_agent_node", "agent_node", ["algorithm:=foo"],
     f"error: parameter algorithm must be one of {list(algorithm_names())}, got 'foo'"),   # the registry's
    ("rsrl_agent_node", "agent_node", ["hidden:=0"], "error: parameter hidden must be within [1, 4096], got 0"),
    ("rsrl_eval_node", "eval_node", ["report_period:=0.0"],
     "error: parameter report_period must be within [0.05, 3600], got 0.0"),
    ("rsrl_eval_node", "eval_node", ["executor:=fast"],
     "error: parameter executor must be one of ['single', 'events'], got 'fast'"),
    ("rsrl_bringup", "env_agent", ["rsrl_env:num_envs:=0"], "error: parameter num_envs must be within [1, 4096], got 0"),
    ("rsrl_bringup", "env_agent", ["rsrl_agent:executor:=single"],
     "error: nodes of one process share one executor, but their `executor` parameters differ: "
     "{'rsrl_env': 'events', 'rsrl_agent': 'single'}"),
    ("rsrl_bringup", "env_agent", ["mode:=eval"],
     "error: -p mode:=eval: `mode` is a parameter of both nodes (lockstep | realtime on rsrl_env, train | eval "
     "on rsrl_agent): give it to one, as -p rsrl_env:mode:=... or -p rsrl_agent:mode:=..."),
    ("rsrl_bringup", "env_agent", ["rsrl_env:pole_length:=[1"],
     "error: -p rsrl_env:pole_length:=[1: '[1' is not a YAML value (ROS reads parameter values as YAML)"),
])
def test_bad_start_up_values_give_one_line_and_exit_2(package, executable, parameters, message):
    args = ["run", package, executable, "--ros-args"]
    for p in parameters:
        args += ["-p", p]
    result = ros2(*args)
    assert result.returncode == 2, result.stdout
    assert message in result.stdout.splitlines(), result.stdout
    assert "Traceback" not in result.stdout


def launch_to_completion(tmp_path, *arguments: str) -> str:
    """`ros2 launch rsrl_bringup train.launch.py ARGUMENTS` until it ends by itself; its output."""
    launch = Typed([ROS2, "launch", "rsrl_bringup", "train.launch.py", *arguments], tmp_path / "launch.log")
    try:
        code = launch.popen.wait(120)
    finally:
        launch.ctrl_c()
    out = launch.output
    assert code == 0, out[-3000:]
    assert "Traceback" not in out, out[-3000:]
    return out


def test_ros2_launch_trains_to_completion_and_ends_with_the_agent(tmp_path):
    out = launch_to_completion(tmp_path, "algorithm:=r_reinforce", "episodes:=5", SHORT_EPISODES,
                               "namespace:=/launched")
    assert "training finished after 5 episodes; exiting" in out, out[-3000:]
    assert re.search(r"\[agent_node-\d\]: process has finished cleanly", out), out[-2000:]
    assert re.search(r"\[env_node-\d\]: process has finished cleanly", out), out[-2000:]   # stopped by the launch


def test_ros2_launch_in_one_process(tmp_path):
    out = launch_to_completion(tmp_path, "episodes:=5", SHORT_EPISODES, "namespace:=/launched_one",
                               "one_process:=true")
    assert "launched_one.rsrl_agent]: training finished after 5 episodes; exiting" in out, out[-3000:]
    assert "launched_one.rsrl_env]: CartPole x1, lockstep" in out, out[-3000:]
    assert re.search(r"\[env_agent-\d\]: process has finished cleanly", out), out[-2000:]


def test_ctrl_c_stops_a_launched_graph_cleanly(tmp_path):
    launch = Typed([ROS2, "launch", "rsrl_bringup", "train.launch.py", "episodes:=100000",
                    SHORT_EPISODES, "namespace:=/interrupted"], tmp_path / "launch.log")
    try:
        launch.wait_for_output(r"listening on '/interrupted/env/step'", timeout=90)
        time.sleep(3.0)   # training under way
    finally:
        code = launch.ctrl_c()
    out = launch.output
    assert code == 0, out[-3000:]
    trained = re.search(r"rsrl_agent\]: shutting down: (\d+) training episodes", out)
    assert trained and int(trained.group(1)) > 0, out[-2000:]
    assert re.search(r"rsrl_env\]: shutting down after \d+ steps", out), out[-2000:]
    assert len(re.findall(r"process has finished cleanly", out)) == 2, out[-2000:]
    assert "Traceback" not in out


def test_rsrl_command_line_help_and_refusals():
    rsrl = [str(REPO / "ros_ws/install/rsrl_bringup/lib/rsrl_bringup/rsrl")]
    help_text = subprocess.run(rsrl + ["launch", "--help"], capture_output=True, text=True).stdout
    assert "(default: 500)" in help_text and "(default: r_reinforce)" in help_text, help_text
    help_text = subprocess.run(rsrl + ["demo", "--help"], capture_output=True, text=True).stdout
    assert "(default: 300)" in help_text and "(default: -0.1)" in help_text, help_text
    refused = subprocess.run(rsrl + ["launch", "train", "--algorithm", "foo", "--print"],
                             capture_output=True, text=True)
    assert refused.returncode == 2 and "invalid choice: 'foo'" in refused.stderr, refused
    assert refused.stdout == ""
    replay_help = subprocess.run(rsrl + ["replay", "--help"], capture_output=True, text=True).stdout
    from rsrl_common.topics import ENV_STEP, EPISODE_SUMMARY
    assert f"/{ENV_STEP} /{EPISODE_SUMMARY}" in " ".join(replay_help.split()), replay_help


def test_launch_graph_algorithms_are_the_agents():
    from rsrl_agent_node.algorithms import ALGORITHMS
    from rsrl_bringup.launch_graph import ALGORITHMS as LAUNCH_ALGORITHMS
    assert tuple(LAUNCH_ALGORITHMS) == tuple(ALGORITHMS)
