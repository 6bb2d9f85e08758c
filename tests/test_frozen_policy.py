"""The eval-mode policy of the agent node (protocol.FrozenPolicy) acts as the core's act() would.

FrozenPolicy acts for N environments with one numpy copy of the agent's actor; environment i
must act exactly as a K = 1 copy of the agent with seed + i, train off, would through the core's
torch act(). No ROS here.
"""
import numpy as np
import pytest
import torch

from rsrl_agent_node.algorithms import make_agents
from rsrl_agent_node.protocol import FrozenPolicy
from rsrl_env_node.vector_env import make_vector_env


def core_copy(agents, env_id: int, obs_size: int, num_actions: int):
    """A K = 1 agent with the agent's weights and draw counter, sampling from seed + env_id."""
    seed = int(agents.seed[0]) + env_id
    copy = make_agents("r_reinforce", obs_size, num_actions, 16, beta=-0.1, lr_actor=0.01, seed=seed)
    with torch.no_grad():
        copy.actor.flat.copy_(agents.actor.flat)
    copy.rng_counter = agents.rng_counter
    copy.train = False
    return copy


@pytest.mark.parametrize("kind, obs_size, num_actions", [("CartPole", 4, 2), ("Acrobot", 6, 3)])
def test_probabilities_equal_the_torch_forward_to_1e12(kind, obs_size, num_actions):
    for seed in range(5):
        agents = make_agents("r_ac", obs_size, num_actions, 16, beta=-0.01, lr_actor=0.01, lr_critic=0.01, seed=seed)
        with torch.no_grad():   # weights of a trained size, not only the small initial ones
            agents.actor.flat.mul_(1 + 5 * seed)
        x = np.random.default_rng(seed).normal(scale=3.0, size=(500, obs_size))
        numpy_probs = agents.actor.numpy_copy(0).probs(x)
        torch_probs = torch.softmax(agents.actor(torch.from_numpy(x)[None].expand(1, -1, -1))[0], dim=-1)
        np.testing.assert_allclose(numpy_probs, torch_probs.detach().numpy(), rtol=0, atol=1e-12)


@pytest.mark.parametrize("greedy", [False, True])
def test_each_environment_acts_as_a_core_copy_with_seed_plus_i(greedy):
    num_envs, steps = 5, 300
    agents = make_agents("r_reinforce", 4, 2, 16, beta=-0.1, lr_actor=0.01, seed=11)
    with torch.no_grad():   # sharper than the initial weights, so the greedy action varies too
        agents.actor.flat.mul_(20)
    agents.act(np.zeros((1, 4)))   # the agent's counter is not at 0 when eval starts
    frozen = FrozenPolicy(agents, greedy=greedy)
    copies = [core_copy(agents, i, 4, 2) for i in range(num_envs)]
    for c in copies:
        c.greedy = greedy
    env = make_vector_env("CartPole", num_envs=num_envs, seed=3)
    obs = env.reset()
    actions_seen = set()
    for _ in range(steps):
        actions = frozen.act_many(list(range(num_envs)), obs.astype(np.float64))
        expected = [int(c.act(obs[i:i + 1].astype(np.float64))[0]) for i, c in enumerate(copies)]
        assert actions.tolist() == expected
        actions_seen.update(expected)
        obs, _, terminated, truncated = env.step(actions)
        if (terminated | truncated).any():
            obs = env.reset(mask=terminated | truncated)
    assert actions_seen == {0, 1}   # both actions occur, so a constant answer would fail
    assert frozen.copies == {i: int(agents.rng_counter[0]) + steps for i in range(num_envs)}


def test_copies_are_refreshed_only_after_the_agent_learnt():
    agents = make_agents("r_reinforce", 4, 2, 16, beta=-0.1, lr_actor=0.5, seed=2)
    frozen = FrozenPolicy(agents)
    x = np.array([[0.1, 0.5, -0.2, 0.3]])
    before = frozen._refresh().probs(x)
    env = make_vector_env("CartPole", num_envs=1, seed=0)
    obs = env.reset()
    while True:   # one training episode: R-REINFORCE updates at its end
        agents.act(obs.astype(np.float64))
        frozen.invalidate()
        obs, reward, terminated, truncated = env.step(agents.last_action.numpy())
        agents.observe(reward, obs.astype(np.float64), terminated, truncated)
        if terminated[0] or truncated[0]:
            break
        np.testing.assert_array_equal(frozen._refresh().probs(x), before)   # not learnt yet: the same copy
    assert int(agents.updates_done[0]) == 1
    frozen.invalidate()
    after = frozen._refresh().probs(x)
    np.testing.assert_allclose(after, agents.actor.numpy_copy(0).probs(x), rtol=0, atol=0)
    assert np.abs(after - before).max() > 1e-6
