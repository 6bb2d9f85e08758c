"""The entry points as a new user met them (issue 32): `rsrl demo` refusals and `--env Acrobot`,
`rsrl launch ... -p eval:exit_when_done:=true`, `ros2 launch ... algorithm:=foo`, a second env
node in one namespace, the episode cap per entry point, and the episode counts of a one-process
launch. Each runs the real command as a subprocess, on short episodes."""
from __future__ import annotations

import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from ros_support import Process, start_node, wait_for

REPO = Path(__file__).resolve().parents[1]
RSRL = shutil.which("rsrl")
ROS2 = shutil.which("ros2")
needs_rsrl = pytest.mark.skipif(RSRL is None, reason="`rsrl` is not installed (make setup)")
needs_ros2 = pytest.mark.skipif(ROS2 is None, reason="no `ros2` command (make setup)")


def _default_sigint():
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def typed(args: list[str], log: Path) -> Process:
    """Started as a user types it: its own process group, SIGINT at its default."""
    proc = Process.__new__(Process)
    proc.args, proc.log_path = args, log
    proc._log = open(log, "wb")
    proc.popen = subprocess.Popen(args, stdout=proc._log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                  start_new_session=True, preexec_fn=_default_sigint)
    return proc


# ----------------------------------------------------------------------------- item 4, item 2
@needs_rsrl
@pytest.mark.parametrize("arguments, message", [
    (["--pole-lengths", "100"], "--pole-lengths 100: pole length 100.0 m is outside the valid CartPole range"),
    (["--pole-lengths", "0.5", "-1"], "--pole-lengths -1: pole length -1.0 m is outside the valid CartPole range"),
    (["--env", "Acrobot", "--pole-lengths", "0.1"], "pole length 0.1 m is outside the valid Acrobot range"),
    (["--eval-episodes", "0"], "--eval-episodes must be >= 1, got 0"),
])
def test_demo_refuses_bad_arguments_before_anything_starts(tmp_path, arguments, message):
    started = time.monotonic()
    done = subprocess.run([RSRL, "demo", *arguments, "--bag-dir", str(tmp_path / "bags")],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done
    assert done.stdout == "", done.stdout                     # no node was started
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rsrl demo: error: ") and message in lines[0], done.stderr
    assert not (tmp_path / "bags").exists()                    # nothing written either
    assert time.monotonic() - started < 15


@needs_rsrl
@pytest.mark.ros
def test_demo_env_acrobot_trains_evaluates_and_prints_the_table(tmp_path):
    """The path the README shows, on 15-step episodes: Acrobot's spec sets the graph up and the
    evaluator sweeps the given link lengths."""
    done = subprocess.run(
        [RSRL, "demo", "--env", "Acrobot", "--one-process", "--train-episodes", "2", "--eval-episodes", "2",
         "--pole-lengths", "0.7", "1.3", "-p", "env:max_episode_steps:=15", "--bag-dir", str(tmp_path)],
        capture_output=True, text=True, timeout=240, preexec_fn=_default_sigint)
    out = done.stdout + done.stderr
    assert done.returncode == 0, out[-3000:]
    assert "rsrl_agent:hidden:=64" in out and "rsrl_agent:lr_actor:=0.005" in out, out[-3000:]
    assert "trained at 1 m" in out, out[-3000:]
    rows = re.findall(r"^\s+(0\.70|1\.30)\s+2\s+(-?\d+\.\d)", out, re.M)
    assert [length for length, _ in rows] == ["0.70", "1.30"], out[-2000:]
    assert all(-15.0 <= float(mean) <= 0.0 for _, mean in rows), rows   # Acrobot: -1 per step


def test_demo_graph_takes_the_environments_spec():
    import argparse

    from rsrl_bringup import demo
    from rsrl_bringup.cli import DefaultsHelpFormatter
    from rsrl_common.env_spec import env_spec
    parser = argparse.ArgumentParser(formatter_class=DefaultsHelpFormatter)
    demo.add_arguments(parser)
    for kind in ("CartPole", "Acrobot"):
        spec = env_spec(kind)
        graph = {n.key: n.parameters for n in demo.demo_graph(parser.parse_args(["--env", kind]))}
        assert graph["env"]["env"] == graph["agent"]["env"] == kind
        assert graph["env"]["max_episode_steps"] == spec.episode_cap == 200
        assert graph["agent"]["hidden"] == spec.hidden and graph["agent"]["lr_actor"] == spec.lr_actor
        assert graph["eval"]["sweep_pole_lengths"] == list(spec.test_lengths)
        assert spec.nominal_length in spec.test_lengths
    # the learning rate of another algorithm stays the agent's own default
    assert "lr_actor" not in demo.demo_graph(parser.parse_args(["--algorithm", "r_ac"]))[1].parameters


# ----------------------------------------------------------------------------- item 3
@needs_rsrl
@needs_ros2
@pytest.mark.ros
def test_rsrl_launch_ends_with_success_when_the_evaluator_exits_after_its_sweep(tmp_path):
    launch = typed([RSRL, "launch", "train", "--eval", "--episodes", "2", "--namespace", "/done",
                    "-p", "env:max_episode_steps:=10", "-p", "agent:after_training:=eval",
                    "-p", "eval:sweep_pole_lengths:=[0.4, 0.6]", "-p", "eval:sweep_episodes:=1",
                    "-p", f"eval:bag_dir:={tmp_path}", "-p", "eval:exit_when_done:=true"], tmp_path / "launch.log")
    try:
        # the agent's own log says so; the launcher's progress line can miss summaries sent before
        # its listener was discovered (two 10-step episodes take a few ms)
        wait_for(lambda: "training finished after 2 episodes" in launch.output, 120, "training to end",
                 process=launch)
        deadline = time.monotonic() + 60
        while launch.alive() and time.monotonic() < deadline:   # as the user did: ros2 service call
            answer = subprocess.run([ROS2, "service", "call", "/done/eval/start_sweep", "std_srvs/srv/Trigger"],
                                    capture_output=True, text=True, timeout=60).stdout
            if "success=True" in answer:
                break
            time.sleep(1.0)   # the evaluator has not seen an eval episode yet
        code = launch.popen.wait(120)
    finally:
        launch.kill()
    out = launch.output
    assert code == 0, out[-3000:]
    assert "[rsrl] eval finished with exit code 0" in out and "unexpectedly" not in out, out[-3000:]
    assert "[rsrl] all nodes stopped; exit code 0" in out


# ----------------------------------------------------------------------------- item 6, item 9
@needs_ros2
@pytest.mark.ros
def test_ros2_launch_exits_non_zero_when_a_node_refuses_its_parameters(tmp_path):
    launch = typed([ROS2, "launch", "rsrl_bringup", "train.launch.py", "algorithm:=foo",
                    "namespace:=/refused"], tmp_path / "launch.log")
    try:
        code = launch.popen.wait(120)
    finally:
        launch.kill()
    out = launch.output
    assert code != 0, out[-3000:]
    assert "algorithm" in out and "foo" in out, out[-3000:]   # the agent's own refusal
    assert re.search(r"agent_node-\d+ exited with code 2; stopping the graph", out), out[-3000:]


@needs_ros2
@pytest.mark.ros
def test_one_process_launch_env_and_agent_count_the_same_episodes(tmp_path):
    launch = typed([ROS2, "launch", "rsrl_bringup", "train.launch.py", "one_process:=true", "episodes:=6",
                    "max_episode_steps:=15", "namespace:=/counted"], tmp_path / "launch.log")
    try:
        code = launch.popen.wait(120)
    finally:
        launch.kill()
    out = launch.output
    assert code == 0, out[-3000:]
    assert "training finished after 6 episodes" in out, out[-3000:]
    finished = re.search(r"rsrl_env\]: shutting down after \d+ steps, (\d+) finished episodes", out)
    assert finished and int(finished.group(1)) == 6, out[-3000:]


# ----------------------------------------------------------------------------- item 5
@needs_ros2
@pytest.mark.ros
def test_a_second_env_node_in_the_namespace_is_reported_by_every_node(tmp_path):
    first = start_node("rsrl_env_node", "env_node", tmp_path, ros_args=["-p", "max_episode_steps:=20"], name="first")
    agent = start_node("rsrl_agent_node", "agent_node", tmp_path, name="agent")
    second = evaluator = None
    try:
        wait_for(lambda: "listening on" in agent.output, 60, "the agent", process=agent)
        time.sleep(2 * 2.0 + 0.5)   # control: two checks with one env node say nothing
        assert "publishers" not in agent.output and "another publisher" not in first.output
        second = typed([ROS2, "run", "rsrl_env_node", "env_node", "--ros-args", "-p", "max_episode_steps:=20"],
                       tmp_path / "second.log")
        evaluator = start_node("rsrl_eval_node", "eval_node", tmp_path, ros_args=["-p", f"bag_dir:={tmp_path}"],
                               name="eval")
        shared = "another publisher of /env/step exists in this namespace (2 publishers"
        wait_for(lambda: shared in second.output, 60, "the second env node's warning", process=second)
        wait_for(lambda: shared in first.output, 30, "the first env node's warning", process=first)
        loud = "/env/step has 2 publishers (/rsrl_env, /rsrl_env): the {} is reading"
        wait_for(lambda: loud.format("agent") in agent.output, 60, "the agent's error", process=agent)
        wait_for(lambda: loud.format("evaluator") in evaluator.output, 30, "the evaluator's error",
                 process=evaluator)
        time.sleep(2 * 2.0)   # two more checks: said once, not on every check
        assert agent.output.count(loud.format("agent")) == 1
        second.interrupt()
        wait_for(lambda: "/env/step has one publisher again" in agent.output, 30, "the agent to notice")
    finally:
        for proc in (evaluator, second, agent, first):
            if proc is not None:
                proc.interrupt()


# ----------------------------------------------------------------------------- item 7
def _ros2_once_discovered(*args: str, timeout: float = 30.0) -> str:
    """stdout of `ros2 ARGS`, retried while the CLI's daemon has not discovered the node yet
    ("Node not found": discovery, not the node, is what the first calls may wait for)."""
    deadline = time.monotonic() + timeout
    while True:
        done = subprocess.run([ROS2, *args], capture_output=True, text=True, timeout=60)
        if done.returncode == 0 or time.monotonic() > deadline:
            return done.stdout + done.stderr
        time.sleep(0.5)


@needs_ros2
@pytest.mark.ros
def test_episode_cap_per_entry_point_is_what_the_docs_say(tmp_path):
    env = typed([ROS2, "run", "rsrl_env_node", "env_node"], tmp_path / "env.log")
    try:
        wait_for(lambda: "publishing" in env.output, 60, "env node", process=env)
        value = _ros2_once_discovered("param", "get", "/rsrl_env", "max_episode_steps")
        described = _ros2_once_discovered("param", "describe", "/rsrl_env", "max_episode_steps")
    finally:
        env.interrupt()
    assert "Integer value is: 500" in value, value
    assert "rsrl launch" in described and "200" in described, described
    printed = subprocess.run([sys.executable, "-m", "rsrl_bringup.cli", "launch", "train", "--print"],
                             capture_output=True, text=True, timeout=60).stdout
    assert "max_episode_steps:=200" in printed, printed
    nodes_doc = (REPO / "docs" / "nodes.md").read_text()
    assert "max_episode_steps" in nodes_doc and "500" in nodes_doc and "200" in nodes_doc
