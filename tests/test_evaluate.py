"""`rsrl evaluate` (in-process) gives the ROS sweep's episodes, return by return (issue 29, item 3).

A checkpoint of an untrained but sharpened R-REINFORCE policy (varied returns, short episodes);
env_node with two environments, agent_node in eval mode from the checkpoint, eval_node sweeping
two pole lengths: the counted episodes of each level (from the sweep report and the bag) equal
evaluate_checkpoint's at the same seeds, in the same order. Also `rsrl evaluate` as a command.
Runtime: ~15 s on 2 shared cores (process start-up dominates).
"""
from __future__ import annotations

import json
import subprocess
import sys

import pytest
from ros_support import start_node, wait_for

LENGTHS = [0.4, 0.8]
EPISODES = 6
SWEEP_SEED = 5
AGENT_SEED = 7
CAP = 60


def make_checkpoint(path):
    import torch

    from rsrl_agent_node.algorithms import make_agents, save
    from rsrl_agent_node.algorithms.defaults import DEFAULTS

    d = DEFAULTS["r_reinforce"]   # the agent node's defaults: its checkpoint check compares them
    agents = make_agents("r_reinforce", 4, 2, 16, beta=-0.1, gamma=0.99, lr_actor=d["lr_actor"],
                         seed=AGENT_SEED, weight_form="alg1")
    with torch.no_grad():
        agents.actor.flat.mul_(4)   # a policy that leans: returns that differ episode to episode
    save(agents, path)
    return path


@pytest.mark.ros
def test_in_process_evaluation_gives_the_ros_sweeps_episodes(tmp_path):
    from rsrl_bringup.evaluate import evaluate_checkpoint
    from rsrl_eval_node.bag_reader import read_bag

    checkpoint = make_checkpoint(tmp_path / "agent.pt")
    bag_dir = tmp_path / "bags"
    env = start_node("rsrl_env_node", "env_node", tmp_path, ros_args=[
        "-p", "num_envs:=2", "-p", f"max_episode_steps:={CAP}", "-p", "seed:=123"])
    agent = start_node("rsrl_agent_node", "agent_node", tmp_path, ros_args=[
        "-p", "algorithm:=r_reinforce", "-p", "beta:=-0.1", "-p", f"seed:={AGENT_SEED}",
        "-p", "mode:=eval", "-p", f"checkpoint:={checkpoint}"])
    ev = start_node("rsrl_eval_node", "eval_node", tmp_path, ros_args=[
        "-p", f"bag_dir:={bag_dir}", "-p", f"sweep_pole_lengths:={LENGTHS}",
        "-p", f"sweep_episodes:={EPISODES}", "-p", f"sweep_seed:={SWEEP_SEED}",
        "-p", "sweep_autostart:=true", "-p", "exit_when_done:=true"])
    try:
        wait_for(lambda: not ev.alive(), 120, "the sweep to finish and the evaluator to exit", process=None)
        assert ev.popen.returncode == 0, ev.output[-3000:]
    finally:
        for process in (ev, agent, env):
            process.interrupt()
    [bag] = sorted(bag_dir.glob("*.mcap"))
    report = json.loads(bag.with_name(bag.stem + ".sweep-1.json").read_text())
    contents = read_bag(bag)
    ros = {}
    for row in report["rows"]:
        episodes = [contents.episodes[tuple(key)] for key in row["episodes"]]
        ros[row["pole_length"]] = [(ep.env_id, ep.summary["episode_return"], ep.summary["length"])
                                   for ep in episodes]
    in_process = evaluate_checkpoint(checkpoint, LENGTHS, EPISODES, SWEEP_SEED, num_envs=2,
                                     max_episode_steps=CAP)
    expected = {length: [(e.env_id, e.episode_return, e.length) for e in eps] for length, eps in in_process.items()}
    print("ROS sweep:", ros, "\nin-process:", expected)
    assert ros == expected
    returns = [r for eps in expected.values() for _, r, _ in eps]
    assert len(set(returns)) > 3, "returns should vary, or equal lists would prove little"
    assert {env_id for eps in expected.values() for env_id, _, _ in eps} == {0, 1}
    # every counted episode carries the seed the rule gives it (env i's stream: level seed + i)
    from rsrl_env_node.vector_env import episode_seed
    from rsrl_eval_node.sweep_plan import level_seed
    for n, eps in enumerate(in_process.values()):
        for e in eps:
            assert e.episode_seed == episode_seed(level_seed(SWEEP_SEED, n) + e.env_id, e.index)


def test_rsrl_evaluate_prints_the_table(tmp_path):
    checkpoint = make_checkpoint(tmp_path / "agent.pt")
    out = tmp_path / "episodes.json"
    done = subprocess.run([sys.executable, "-m", "rsrl_bringup.cli", "evaluate", str(checkpoint),
                           "--pole-lengths", "0.4", "0.8", "--episodes", "5", "--sweep-seed", str(SWEEP_SEED),
                           "--json", str(out)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    rows = [line.split("|")[1:3] for line in done.stdout.splitlines() if line.startswith("|  ")]
    assert [(length.strip(), n.strip()) for length, n in rows] == [("0.4", "5"), ("0.8", "5")], done.stdout
    assert "r_reinforce" in done.stdout and "beta -0.1" in done.stdout, done.stdout
    episodes = json.loads(out.read_text())
    assert [len(v) for v in episodes.values()] == [5, 5]
    bad = subprocess.run([sys.executable, "-m", "rsrl_bringup.cli", "evaluate", str(tmp_path / "nothing.pt")],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "rsrl evaluate:" in bad.stdout, bad.stdout + bad.stderr
    from rsrl_agent_node.algorithms import make_agents, save  # a Gaussian policy (obs size 4, like CartPole)
    save(make_agents("r_ac", 4, 0, 16, action_low=[-3.0], action_high=[3.0]), tmp_path / "gaussian.pt")
    refused = subprocess.run([sys.executable, "-m", "rsrl_bringup.cli", "evaluate", str(tmp_path / "gaussian.pt")],
                             capture_output=True, text=True, timeout=120)
    assert refused.returncode == 2 and "continuous actions" in refused.stdout, refused.stdout + refused.stderr
