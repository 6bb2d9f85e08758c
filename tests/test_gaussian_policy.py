"""The Gaussian policy of the algorithms core on continuous actions (no ROS): sampling, clipping,
batching, greedy acting, checkpoints and learning. Agreement with reference.py over 50 updates:
test_reference.py::test_gaussian_policy_core_equals_reference_after_50_updates."""
import copy
import math

import numpy as np
import pytest
import torch

from rsrl_agent_node import local_loop
from rsrl_agent_node.algorithms import load, make_agents, save
from rsrl_agent_node.algorithms.distributions import LOG_STD_INIT
from rsrl_agent_node.local_loop import run_episodes
from rsrl_common.env_spec import ALL_ENV_SPECS
from rsrl_env_node.env_kinds import make_env

torch.set_num_threads(1)
PENDULUM = ALL_ENV_SPECS["Pendulum"]
ALGORITHMS = [("r_reinforce", {}), ("reinforce_baseline", {"lr_critic": 0.003}), ("r_ac", {"lr_critic": 0.003}),
              ("r_ac", {"lr_critic": 0.003, "variant": "authors"})]


def gaussian_agents(algorithm="r_reinforce", spec=PENDULUM, **kwargs):
    kwargs.setdefault("seed", 0)
    return make_agents(algorithm, spec.observation_size, 0, 16, action_low=spec.action_low,
                       action_high=spec.action_high, **kwargs)


def test_actions_are_clipped_for_the_env_and_learnt_from_the_sample():
    agents = make_agents("r_reinforce", 3, 0, 8, action_low=[-0.1, -2.0], action_high=[0.1, 2.0], seed=[1, 2])
    obs = np.zeros((2, 3))
    sent, sampled = [], []
    for _ in range(400):
        sent.append(agents.act(obs).numpy())
        sampled.append(agents.last_action.numpy())
        agents.observe(np.zeros(2), obs, np.zeros(2, bool), np.zeros(2, bool))
    sent, sampled = np.array(sent), np.array(sampled)            # [steps, K, d]
    assert sent.shape == (400, 2, 2) and sent.dtype == np.float64
    assert np.array_equal(sent, np.clip(sampled, [-0.1, -2.0], [0.1, 2.0]))
    assert (np.abs(sampled[..., 0]) > 0.1).mean() > 0.8           # sigma = 1: most samples exceed 0.1
    mean, log_std = agents.mean_and_log_std(obs)
    assert mean.shape == (2, 2) and np.array_equal(log_std, np.full((2, 2), LOG_STD_INIT))   # no update yet
    z = (sampled - mean[None]) / np.exp(log_std)[None]
    assert abs(z.mean()) < 0.1 and abs(z.std() - 1.0) < 0.05      # N(mu, sigma^2) samples


def test_sampling_and_initial_weights_do_not_depend_on_K():
    big = gaussian_agents("r_ac", seed=[5, 9, 5], lr_critic=0.01)
    one = gaussian_agents("r_ac", seed=9, lr_critic=0.01)
    assert torch.equal(big.actor.flat[1], one.actor.flat[0]) and torch.equal(big.actor.flat[0], big.actor.flat[2])
    # the mean network is the same seed's discrete-shaped net: log std adds no draw
    discrete = make_agents("r_ac", PENDULUM.observation_size, 1, 16, seed=9, lr_critic=0.01)
    assert torch.equal(one.actor.flat[0, :-1], discrete.actor.flat[0]) and float(one.actor.flat[0, -1]) == LOG_STD_INIT
    assert torch.equal(one.critic.flat, discrete.critic.flat)
    obs = np.random.default_rng(0).normal(size=(3, PENDULUM.observation_size))
    big.train = one.train = False
    ab = np.stack([big.act(obs).numpy() for _ in range(50)])
    a1 = np.stack([one.act(obs[1:2]).numpy() for _ in range(50)])
    assert np.array_equal(ab[:, 1], a1[:, 0])


def test_greedy_evaluation_acts_with_the_mean():
    agents = gaussian_agents(lr_actor=0.0)
    agents.train, agents.greedy = False, True
    obs = np.array([[1.0, 0.0, 0.3]])
    mean, _ = agents.mean_and_log_std(obs)
    assert np.array_equal(agents.act(obs).numpy(), np.clip(mean, -2.0, 2.0))
    with pytest.raises(TypeError, match="no action probabilities"):
        agents.probs(obs)


def test_bad_action_spaces_are_refused():
    with pytest.raises(ValueError, match="low < high"):
        make_agents("r_ac", 3, 0, 8, action_low=[1.0], action_high=[-1.0])
    with pytest.raises(ValueError, match="both action_low and action_high"):
        make_agents("r_ac", 3, 0, 8, action_low=[1.0])
    with pytest.raises(ValueError, match="pass 0"):
        make_agents("r_ac", 3, 2, 8, action_low=[-1.0], action_high=[1.0])


def run(agents, env, obs, steps):
    for _ in range(steps):
        obs = local_loop.step(agents, env, obs)[0]   # the project's one training step
    return obs


@pytest.mark.parametrize("algorithm,options", ALGORITHMS, ids=lambda x: str(x))
def test_checkpoint_roundtrip_continues_bit_identically(tmp_path, algorithm, options):
    betas = [0.0, 0.0] if algorithm == "reinforce_baseline" else [-0.05, 0.0]
    agents = gaussian_agents(algorithm, beta=betas, lr_actor=0.01, seed=[31, 32], **options)
    env = make_env("Pendulum", 2, max_episode_steps=60, seed=3)
    obs = run(agents, env, env.reset(), 150)                 # stops mid-episode on purpose
    path = save(agents, tmp_path / "a.pt")
    env_b, obs_b = copy.deepcopy(env), obs.copy()
    obs = run(agents, env, obs, 200)
    agents_b = load(path)
    assert agents_b.continuous and agents_b.hyperparameters() == agents.hyperparameters()
    obs_b = run(agents_b, env_b, obs_b, 200)
    assert np.array_equal(obs, obs_b)
    assert torch.equal(agents.actor.flat, agents_b.actor.flat)
    assert float((agents.actor.flat[:, -1] - LOG_STD_INIT).abs().max()) > 0     # sigma was learnt
    if agents.has_critic:
        assert torch.equal(agents.critic.flat, agents_b.critic.flat)
    assert torch.equal(agents.rng_counter, agents_b.rng_counter)


EPISODES = 200


@pytest.mark.parametrize("algorithm,hidden,lr_actor,options", [
    ("r_reinforce", 16, 0.01, {"weight_form": "centred"}),
    ("r_ac", 64, 0.0005, {"lr_critic": 0.005}),
])
def test_gaussian_agents_learn_inverted_pendulum(algorithm, hidden, lr_actor, options):
    """InvertedPendulum-v5 (MuJoCo), beta = 0 and beta = -0.01, fixed seeds: a policy that acts at
    random keeps the pole up about 5-10 steps; after 200 episodes the mean of the last 20 returns
    is above 25 for both. (R-REINFORCE with Alg. 1's own weight (1/beta) e^{beta R} does not
    learn here at beta = -0.01: its constant 1/beta = -100 outweighs the returns of ~10; the
    centred weight removes that constant.)"""
    threshold = 25.0
    spec = ALL_ENV_SPECS["InvertedPendulum"]
    env = make_env("InvertedPendulum", 2, seed=10)
    agents = make_agents(algorithm, spec.observation_size, 0, hidden, beta=[0.0, -0.01], lr_actor=lr_actor,
                         seed=[0, 0], action_low=spec.action_low, action_high=spec.action_high, **options)
    returns = [[r.episode_return for r in records] for records in run_episodes(agents, env, EPISODES)]
    first = [float(np.mean(r[:20])) for r in returns]
    last = [float(np.mean(r[EPISODES - 20:EPISODES])) for r in returns]
    print(f"{algorithm}: mean return of the first 20 episodes {first}, of the last 20 {last}; "
          f"by 50 episodes: {[[round(float(np.mean(r[i:i + 50])), 1) for i in range(0, EPISODES, 50)] for r in returns]}")
    assert all(f < 15 for f in first) and all(x > threshold for x in last), (first, last)
    assert math.isfinite(float(agents.actor.flat.abs().max()))


def test_online_agent_answers_continuous_steps_in_train_and_eval_mode():
    """The step protocol (protocol.OnlineAgent) with a Gaussian policy: clipped float rows, a row
    of zeros for a final entry, the same row again for a resend, and in eval mode an episode's
    actions depend on (agent seed, episode seed, step, observation) only."""
    from rsrl_agent_node.protocol import OnlineAgent, StepArrays

    def steps(env_ids, episode, step, obs, done=False, seeds=(11, 12, 13)):
        n = len(env_ids)
        return StepArrays(np.array(env_ids), np.full(n, episode), np.full(n, step), obs, np.ones(n),
                          np.full(n, done), np.zeros(n, bool), np.full(n, np.nan),
                          np.array(seeds[:n], dtype=np.uint64))

    obs = np.random.default_rng(1).normal(size=(3, PENDULUM.observation_size))
    online = OnlineAgent(gaussian_agents("r_ac", lr_critic=0.01), gamma=0.99)
    first, _ = online.answer_step(steps([0], 0, 0, obs[:1]))
    again, _ = online.answer_step(steps([0], 0, 0, obs[:1]))                # the env's resend
    assert first.shape == (1, 1) and first.dtype == np.float64 and np.array_equal(first, again)
    assert np.all(np.abs(first) <= 2.0)
    final, records = online.answer_step(steps([0], 0, 1, obs[:1], done=True))
    assert np.array_equal(final, np.zeros((1, 1))) and len(records) == 1 and online.training_episodes == 1

    online.set_mode("eval")
    a, _ = online.answer_step(steps([0, 1, 2], 1, 0, obs))
    assert a.shape == (3, 1)
    other = OnlineAgent(online.agents, gamma=0.99, mode="eval")             # another order of envs
    b, _ = other.answer_step(steps([2, 0, 1], 1, 0, obs[[2, 0, 1]], seeds=(13, 11, 12)))
    assert np.array_equal(a[[2, 0, 1]], b)
    online.frozen.set_greedy(True)
    mean = online.agents.actor.numpy_copy(0).outputs(obs)
    greedy, _ = online.answer_step(steps([0, 1, 2], 1, 1, obs))
    assert np.array_equal(greedy, np.clip(mean, -2.0, 2.0))
