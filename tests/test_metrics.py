"""The training-metrics interface of the batched agents (agents.metrics, agents.updates,
METRIC_NAMES): keys, shapes, NaN where a key does not apply, refreshed exactly with updates. No ROS."""
import numpy as np
import pytest
import torch

from rsrl_agent_node.algorithms import ALGORITHMS, METRIC_NAMES, make_agents

torch.set_num_threads(1)


def step(agents, obs, done):
    agents.act(obs)
    agents.observe(np.ones(agents.K), obs, done, np.zeros(agents.K, bool))


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_every_key_is_a_float64_vector_and_nan_before_the_first_update(algorithm):
    agents = make_agents(algorithm, 4, 2, 16, seed=[1, 2, 3])
    m = agents.metrics
    assert tuple(m) == METRIC_NAMES
    assert all(v.dtype == np.float64 and v.shape == (3,) and np.isnan(v).all() for v in m.values())
    assert agents.updates.dtype == np.int64 and agents.updates.tolist() == [0, 0, 0]


def test_r_ac_refreshes_every_key_at_every_step():
    agents = make_agents("r_ac", 4, 2, 16, beta=[0.0, -0.1, 0.1], lr_actor=[0.01, 0.02, 0.03], lr_critic=0.005,
                         seed=[1, 2, 3])
    obs = np.random.default_rng(0).normal(size=(3, 4))
    for i in range(3):
        step(agents, obs, np.zeros(3, bool))
        m = agents.metrics
        assert agents.updates.tolist() == [i + 1] * 3
        assert all(np.isfinite(v).all() for v in m.values())
        np.testing.assert_allclose(m["td_error_abs"], agents.last_delta.abs().numpy())
        for net in ("actor", "critic"):
            norms = torch.cat([g.reshape(3, -1) for g in agents.last_grads[net]], 1).norm(dim=1)
            np.testing.assert_allclose(m[f"{net}_grad_norm"], norms.numpy())
        assert m["lr_actor"].tolist() == [0.01, 0.02, 0.03] and m["lr_critic"].tolist() == [0.005] * 3
        assert np.all(m["entropy"] > 0) and np.all(m["entropy"] <= np.log(2) + 1e-12)
        assert np.all(m["log_weight_min"] <= m["log_weight_max"])


def test_an_episodic_agent_is_refreshed_only_at_its_own_episode_end():
    agents = make_agents("r_reinforce", 4, 2, 16, beta=[-0.1, 0.1], seed=[1, 2])
    obs = np.random.default_rng(0).normal(size=(2, 4))
    step(agents, obs, np.array([False, False]))
    assert agents.updates.tolist() == [0, 0] and np.isnan(agents.metrics["actor_loss"]).all()
    step(agents, obs, np.array([True, False]))              # agent 0's 2-step episode ends
    first = agents.metrics
    assert agents.updates.tolist() == [1, 0]
    assert np.isfinite(first["actor_loss"][0]) and np.isnan(first["actor_loss"][1])
    assert np.isnan(first["critic_loss"]).all() and np.isnan(first["td_error_abs"]).all()   # no critic
    step(agents, obs, np.array([False, True]))              # agent 1's 3-step episode ends
    second = agents.metrics
    assert agents.updates.tolist() == [1, 1]
    assert second["actor_loss"][0] == first["actor_loss"][0]   # agent 0 did not update: unchanged
    assert np.isfinite(second["actor_loss"][1])
    # log|w_t| of Alg. 1's weights: beta R_t - log|beta| + t log gamma over agent 1's three steps
    R = np.array([1 + 0.99 + 0.99 ** 2, 1 + 0.99, 1.0])
    log_w = 0.1 * R - np.log(0.1) + np.arange(3) * np.log(0.99)
    assert second["log_weight_min"][1] == pytest.approx(log_w.min()) and second["log_weight_max"][1] == pytest.approx(log_w.max())
