"""`rsrl launch train`: runs the graph to completion, and Ctrl-C stops every child (no orphans).

Runtime here: about 15 s.
"""
from __future__ import annotations

import os
import signal

import psutil
import pytest
from ros_support import Process, node_executable, wait_for

pytestmark = pytest.mark.ros


def rsrl(tmp_path, *args, name="rsrl"):
    return Process([node_executable("rsrl_bringup", "rsrl"), "launch", "train", *args], tmp_path / f"{name}.log")


def test_graph_is_shared_with_the_launch_file():
    from rsrl_bringup.launch_graph import apply_overrides, train_graph
    graph = train_graph(env="Acrobot", algorithm="r_ac", beta=-0.001, episodes=40, evaluate=True)
    assert [(s.package, s.executable, s.name) for s in graph] == [
        ("rsrl_env_node", "env_node", "rsrl_env"), ("rsrl_agent_node", "agent_node", "rsrl_agent"),
        ("rsrl_eval_node", "eval_node", "rsrl_eval")]
    agent = graph[1].parameters
    assert (agent["env"], agent["algorithm"], agent["beta"], agent["max_episodes"]) == ("Acrobot", "r_ac", -0.001, 40)
    apply_overrides(graph, ["agent:lr_actor:=0.005"])
    assert graph[1].parameters["lr_actor"] == "0.005"
    with pytest.raises(SystemExit):
        apply_overrides(graph, ["nosuchnode:x:=1"])


def test_launch_train_runs_to_completion(tmp_path):
    run = rsrl(tmp_path, "--episodes", "5", "--namespace", "/launch_done", "--seed", "3",
               "--checkpoint-dir", str(tmp_path / "ckpt"))
    wait_for(lambda: not run.alive(), 120, "rsrl launch to finish 5 episodes", poll=0.2)
    out = run.output
    assert run.popen.returncode == 0, out[-3000:]
    assert "[agent]" in out and "[env]" in out and "train episode 5:" in out, out[-3000:]
    # progress from the agent's EpisodeSummary messages (launch_graph.TrainingProgress)
    assert "[rsrl] training 5/5 episodes (100%), mean return" in out, out[-3000:]
    assert "launch_done.rsrl_agent" in out                      # the namespace reached the nodes
    assert "[env]   " in out and "shutting down after" in out    # the env was stopped cleanly too
    assert list((tmp_path / "ckpt").glob("agent_*.pt"))


def test_one_process_graph_targets_each_parameter_to_its_node():
    from rsrl_bringup.launch_graph import apply_overrides, command_line, in_one_process, train_graph
    graph = train_graph(algorithm="r_ac", beta=-0.001, episodes=40, evaluate=True)
    apply_overrides(graph, ["agent:lr_actor:=0.005", "env:num_envs:=1"])
    pair, evaluator = in_one_process(graph)
    assert (pair.key, pair.package, pair.executable, evaluator.key) == ("env+agent", "rsrl_bringup", "env_agent", "eval")
    args = command_line(pair, "/ns")
    assert args[0].endswith("/lib/rsrl_bringup/env_agent")
    for rule in ("rsrl_env:mode:=lockstep", "rsrl_agent:mode:=train", "rsrl_agent:lr_actor:=0.005",
                 "rsrl_agent:beta:=-0.001", "rsrl_env:seed:=0", "rsrl_agent:seed:=0"):
        assert args[args.index(rule) - 1] == "-p", (rule, args)
    assert args[-2:] == ["-r", "__ns:=/ns"]


def test_launch_train_in_one_process(tmp_path):
    run = rsrl(tmp_path, "--episodes", "5", "--namespace", "/launch_one", "--one-process", "-p", "agent:log_every:=1",
               name="rsrl_one")
    wait_for(lambda: not run.alive(), 120, "rsrl launch --one-process to finish 5 episodes", poll=0.2)
    out = run.output
    assert run.popen.returncode == 0, out[-3000:]
    assert "[rsrl] starting env+agent:" in out and "train episode 5:" in out, out[-3000:]
    assert "[rsrl] training 5/5 episodes (100%), mean return" in out, out[-3000:]
    assert "launch_one.rsrl_agent" in out and "launch_one.rsrl_env" in out   # both nodes, own names
    assert "[rsrl] env+agent finished with exit code 0" in out, out[-3000:]
    assert "shutting down after" in out and "Traceback" not in out, out[-3000:]


def test_ctrl_c_stops_every_child(tmp_path):
    run = rsrl(tmp_path, "--episodes", "1000000", "--namespace", "/launch_int", "-p", "agent:log_every:=1",
               name="rsrl_int")
    try:
        wait_for(lambda: "train episode 2:" in run.output, 120, "training to be under way", poll=0.2)
        children = psutil.Process(run.popen.pid).children(recursive=True)
        assert len(children) >= 2, [c.cmdline() for c in children]
        os.kill(run.popen.pid, signal.SIGINT)              # Ctrl-C to the launcher only
        run.popen.wait(30)
        assert run.popen.returncode == 130, run.output[-3000:]
        gone, alive = psutil.wait_procs(children, timeout=5)
        assert not alive, [p.pid for p in alive]
        assert "interrupted: stopping every node" in run.output
        assert "SIGKILL" not in run.output                  # both nodes stopped on SIGINT
    finally:
        run.kill()
