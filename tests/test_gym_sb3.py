"""Stable-Baselines3 through rsrl_gym, judged by the evaluator: PPO trained over ROS topics on CartPole
with a fixed seed and budget, then evaluated by policy_node + eval_node's pole-length sweep."""
from __future__ import annotations

import json
import time

import gymnasium as gym
import pytest
from ros_support import start_node, wait_for

import rsrl_gym  # noqa: F401  (registers rsrl/CartPole-v1)

pytestmark = pytest.mark.ros

BUDGET = 2048
SWEEP_EPISODES = 10    # evaluation episodes at the nominal length (deterministic policy, seeded resets)
# A small-rollout PPO (rl-zoo's CartPole settings, shortened): learns CartPole in a few thousand steps.
PPO_SETTINGS = dict(n_steps=256, batch_size=64, n_epochs=10, learning_rate=1e-3, gae_lambda=0.95, gamma=0.98)


def run_sweep(tmp_path, policy: str, lengths: str, episodes: int, *policy_params: str):
    """env_node + policy_node + eval_node with a sweep over `lengths`; the sweep's report (JSON)."""
    bag_dir = tmp_path / "bags"
    env = start_node("rsrl_env_node", "env_node", tmp_path, ros_args=["-p", "seed:=100"])
    agent = start_node("rsrl_agent_node", "policy_node", tmp_path,
                       ros_args=["-p", f"policy:={policy}", *policy_params])
    evaluator = start_node("rsrl_eval_node", "eval_node", tmp_path, ros_args=[
        "-p", f"bag_dir:={bag_dir}", "-p", f"sweep_pole_lengths:={lengths}", "-p", f"sweep_episodes:={episodes}",
        "-p", "sweep_autostart:=true", "-p", "exit_when_done:=true"])
    try:
        wait_for(lambda: not evaluator.alive(), 180, "the evaluator's sweep to finish")
        assert evaluator.popen.returncode == 0, evaluator.output[-3000:]
        assert agent.alive(), agent.output[-3000:]
    finally:
        for process in (evaluator, agent, env):
            process.interrupt()
    [report] = sorted(bag_dir.glob("*.sweep-1.json"))
    return json.loads(report.read_text()), agent.output


def test_ppo_trained_through_rsrl_gym_reaches_150_in_the_evaluators_sweep(tmp_path):
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    env = gym.make("rsrl/CartPole-v1", start_node=True, node_parameters={"seed": 0})
    try:
        start = time.monotonic()
        model = PPO("MlpPolicy", env, seed=0, device="cpu", verbose=0, **PPO_SETTINGS)
        model.learn(BUDGET)
        print(f"PPO: {BUDGET} steps through rsrl_gym in {time.monotonic() - start:.1f} s")
    finally:
        env.close()
    path = tmp_path / "ppo_cartpole.zip"
    model.save(path)

    report, log = run_sweep(tmp_path, f"sb3:PPO:{path}", "[0.5]", SWEEP_EPISODES)
    [row] = report["rows"]
    assert row["pole_length"] == 0.5 and row["num_episodes"] == SWEEP_EPISODES
    assert report["algorithm"] == "sb3_ppo"
    print(f"evaluator's sweep at 0.5 m: mean return {row['mean']:.1f} over {row['num_episodes']} episodes")
    assert row["mean"] >= 150, row
    assert "deterministic" in log
