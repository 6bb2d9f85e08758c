"""policy_node and its core (external_policy): policy strings, the per-episode sampling stream, and a
node run whose episodes equal the same policy run on gymnasium's CartPole with the same seed."""
from __future__ import annotations

import numpy as np
import pytest

from rsrl_agent_node import external_policy as ext
from rsrl_agent_node.protocol import episode_stream, episode_uniforms


def lean_probs(obs):
    """Push towards the side the pole leans to, with probability 0.9."""
    right = np.where(obs[:, 2] + 0.5 * obs[:, 3] > 0, 0.9, 0.1)
    return np.stack([1 - right, right], axis=1)


def lean_actions(obs):
    return (obs[:, 2] + 0.5 * obs[:, 3] > 0).astype(np.int64)


def test_parse_names_the_three_kinds_and_refuses_anything_else():
    assert ext.parse("sb3:PPO:/m.zip") == ("sb3", "PPO", "/m.zip")
    assert ext.parse("torchscript:/m.pt") == ("torchscript", "", "/m.pt")
    assert ext.parse("python:pkg.mod:act") == ("python", "pkg.mod", "act")
    for bad in ("", "sb3:/m.zip", "onnx:/m.onnx", "python:mod"):
        with pytest.raises(ext.PolicyError, match="expected"):
            ext.parse(bad)
    with pytest.raises(ext.PolicyError, match="no such algorithm"):
        ext.load("sb3:NOPE:/m.zip", 4, 2)
    with pytest.raises(ext.PolicyError, match="cannot import"):
        ext.load("python:no_such_module_here:act", 4, 2)


def test_sampled_draws_follow_the_frozen_policys_per_episode_rule():
    """The rsrl agent's rule (docs/reproducibility.md): step t of the episode with seed e draws
    uniform number t of episode_stream(policy seed, e), whatever else is in the message."""
    policy = ext.Policy("lean", lean_probs, lean_actions, 2)
    obs = np.tile([0.0, 0.0, 0.05, 0.0], (3, 1))   # leaning right: p(right) = 0.9
    seeds, steps = np.array([11, 11, 2**63 + 7], dtype=np.uint64), np.array([3, 4, 0])
    together = ext.FrozenExternalPolicy(policy, seed=5, deterministic=False)
    both = together.act_many([0, 1, 2], obs, seeds, steps)
    singles = [int(together.act_many([i], obs[:1], seeds[i:i + 1], steps[i:i + 1])[0]) for i in range(3)]
    assert both.tolist() == singles   # a message of 3 environments draws what 3 messages of one do
    u = episode_uniforms(episode_stream(5, seeds), steps)
    assert both.tolist() == (u >= 0.1).astype(int).tolist()
    # sampling follows the probabilities; another policy seed gives another stream
    n = 4000
    many = together.act_many(np.arange(n), np.tile(obs[0], (n, 1)), np.arange(n, dtype=np.uint64), np.zeros(n, int))
    assert abs(many.mean() - 0.9) < 0.02
    assert not np.array_equal(episode_stream(5, seeds), episode_stream(6, seeds))
    # deterministic: the most probable action, whatever the stream
    greedy = ext.FrozenExternalPolicy(policy, seed=5, deterministic=True)
    assert greedy.act_many([0, 1, 2], obs, seeds, steps).tolist() == [1, 1, 1]


def test_torchscript_logits_and_a_policy_with_bad_output(tmp_path):
    import torch

    class Linear(torch.nn.Module):
        def forward(self, x):
            return torch.stack([-x[:, 2] * 100, x[:, 2] * 100], dim=1)

    path = tmp_path / "lean.pt"
    torch.jit.script(Linear()).save(str(path))
    policy = ext.load(f"torchscript:{path}", 4, 2)
    obs = np.array([[0, 0, 0.1, 0], [0, 0, -0.1, 0]])
    assert policy.act(obs, np.array([0.5, 0.5]), deterministic=True).tolist() == [1, 0]
    np.testing.assert_allclose(policy.probs(obs).sum(axis=1), 1.0)
    with pytest.raises(ext.PolicyError, match="shape"):
        ext.load(f"torchscript:{path}", 4, 3)   # checked when loading, not at the first step
    broken = ext.Policy("broken", lambda o: np.full((len(o), 2), 0.7), lambda o: np.full(len(o), 5), 2)
    with pytest.raises(ext.PolicyError, match="summing to 1"):
        broken.act(obs, np.zeros(2), deterministic=False)
    with pytest.raises(ext.PolicyError, match=r"in \[0, 2\)"):
        broken.act(obs, np.zeros(2), deterministic=True)


@pytest.mark.ros
def test_policy_node_episodes_equal_the_same_policy_on_gymnasium(tmp_path):
    """python:module:function in the node: its first episodes (returns, lengths) are those of the
    same function acting on gymnasium.make("CartPole-v1") reset with each episode's seed."""
    import gymnasium as gym
    from ros_support import spinning_node, start_node, wait_for

    from rsrl_common.topics import EPISODE_SUMMARY, STREAM_QOS
    from rsrl_env_node.vector_env import episode_seed
    from rsrl_msgs.msg import EpisodeSummary

    (tmp_path / "lean_policy.py").write_text(
        "import numpy as np\n\ndef act(obs):\n    return (obs[:, 2] + 0.5 * obs[:, 3] > 0).astype(np.int64)\n")
    reference = gym.make("CartPole-v1", max_episode_steps=120)
    expected = []
    for k in range(3):   # episode k of the env node's stream (seed 3) has seed episode_seed(3, k)
        obs, total, done = reference.reset(seed=episode_seed(3, k))[0], 0.0, False
        while not done:
            obs, reward, terminated, truncated, _ = reference.step(int(lean_actions(obs[None])[0]))
            total, done = total + reward, terminated or truncated
        expected.append(total)

    with spinning_node("summary_listener", namespace="/policy_test") as node:
        summaries = []
        node.create_subscription(EpisodeSummary, EPISODE_SUMMARY, summaries.append, STREAM_QOS)
        agent = start_node("rsrl_agent_node", "policy_node", tmp_path, env={"PYTHONPATH": f"{tmp_path}:"
                           + __import__("os").environ.get("PYTHONPATH", "")},
                           ros_args=["-r", "__ns:=/policy_test", "-p", "policy:=python:lean_policy:act"])
        # the env starts once the listener sees the agent's summaries topic: under load, discovery
        # can take longer than the first episodes, and a missed summary is never sent again
        env = None
        try:
            wait_for(lambda: node.count_publishers(EPISODE_SUMMARY) >= 1, 60, "the agent's summaries topic",
                     process=agent)
            env = start_node("rsrl_env_node", "env_node", tmp_path, ros_args=[
                "-r", "__ns:=/policy_test", "-p", "seed:=3", "-p", "max_episode_steps:=120"])
            wait_for(lambda: len(summaries) >= 3, 60, "three episode summaries", process=agent)
        finally:
            agent.interrupt()
            if env is not None:
                env.interrupt()
    first = sorted(summaries, key=lambda m: m.episode)[:3]
    assert [m.episode for m in first] == [0, 1, 2]
    assert [m.episode_return for m in first] == expected
    assert {(m.mode, m.algorithm, m.beta) for m in first} == {("eval", "python_act", 0.0)}
    assert "shutting down" in agent.output


@pytest.mark.ros
def test_a_bad_policy_string_stops_the_node_with_one_line(tmp_path):
    from ros_support import start_node, wait_for

    agent = start_node("rsrl_agent_node", "policy_node", tmp_path, ros_args=["-p", "policy:=onnx:/x.onnx"])
    wait_for(lambda: not agent.alive(), 30, "the policy node to refuse its policy")
    assert agent.popen.returncode == 2
    assert "error: parameter policy: policy 'onnx:/x.onnx': expected" in agent.output
    assert "Traceback" not in agent.output
