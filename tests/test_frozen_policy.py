"""The eval-mode policy of the agent node (protocol.FrozenPolicy) acts as the core's act() would.

FrozenPolicy acts for N environments with one numpy copy of the agent's actor; the action at step
t of the episode seeded s must be the core's torch probabilities sampled with uniform number t of
episode_stream(agent seed, s), whatever ran before. No ROS here.
"""
import numpy as np
import pytest
import torch

from rsrl_agent_node.algorithms import make_agents
from rsrl_agent_node.algorithms.rng import choose_actions, uniform_block
from rsrl_agent_node.protocol import FrozenPolicy, episode_stream
from rsrl_env_node.vector_env import make_vector_env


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


def core_actions(agents, obs, episode_seeds, steps, greedy):
    """The rule, written out with the core's torch actor: the action at step t of the episode
    seeded s uses uniform number t of episode_stream(agent seed, s)."""
    with torch.no_grad():
        probs = torch.softmax(agents.actor(torch.from_numpy(obs)[None])[0], dim=-1).numpy()
    u = uniform_block(episode_stream(int(agents.seed[0]), episode_seeds), np.asarray(steps, dtype=np.int64), 1)[:, 0]
    return choose_actions(probs, u, greedy=greedy)


@pytest.mark.parametrize("greedy", [False, True])
def test_each_episode_samples_from_its_own_stream(greedy):
    num_envs, steps = 5, 300
    agents = make_agents("r_reinforce", 4, 2, 16, beta=-0.1, lr_actor=0.01, seed=11)
    with torch.no_grad():   # sharper than the initial weights, so the greedy action varies too
        agents.actor.flat.mul_(20)
    agents.act(np.zeros((1, 4)))   # the agent's own counter is not at 0 when eval starts: it plays no part
    frozen = FrozenPolicy(agents, greedy=greedy)
    env = make_vector_env("CartPole", num_envs=num_envs, seed=3, seed_every_episode=True)
    obs = env.reset()
    actions_seen, episodes = set(), {}
    for _ in range(steps):
        seeds, at = env.episode_seed, env.episode_steps.copy()
        actions = frozen.act_many(list(range(num_envs)), obs.astype(np.float64), seeds, at)
        assert actions.tolist() == core_actions(agents, obs.astype(np.float64), seeds, at, greedy).tolist()
        for i in range(num_envs):
            episodes.setdefault(int(seeds[i]), []).append((obs[i].astype(np.float64), int(at[i]), int(actions[i])))
        actions_seen.update(actions.tolist())
        obs, _, terminated, truncated = env.step(actions)
        if (terminated | truncated).any():
            obs = env.reset(mask=terminated | truncated)
    assert actions_seen == {0, 1}   # both actions occur, so a constant answer would fail
    # an episode's actions depend on its seed only: replayed alone, in another row, after other
    # episodes and in reverse order of episodes, the same actions
    replay = FrozenPolicy(agents, greedy=greedy)
    assert len(episodes) > num_envs
    for seed, rows in reversed(list(episodes.items())):
        got = [replay.act(99, o, seed, t) for o, t, _ in rows]
        assert got == [a for _, _, a in rows]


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
