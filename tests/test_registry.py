"""Adding an algorithm is one file (algorithms/registry.py, docs/adding_an_algorithm.md), proven by
algorithms/r_reinforce_entropy.py; and a parameter an algorithm does not use is refused. No ROS."""
import argparse
import csv
import json

import gymnasium as gym
import numpy as np
import pytest
import torch

from rsrl_agent_node.algorithm_names import algorithm_names
from rsrl_agent_node.algorithms import ALGORITHMS, algorithm_class, make_agents
from rsrl_research import engine, presets, ray_sweep, sweep

torch.set_num_threads(1)


def test_the_new_file_is_registered_and_listed_without_torch():
    assert ALGORITHMS[:3] == ("r_reinforce", "reinforce_baseline", "r_ac")
    assert "r_reinforce_entropy" in ALGORITHMS
    assert algorithm_names() == ALGORITHMS           # what `rsrl launch` offers, read without importing torch
    assert algorithm_class("R_Reinforce_Entropy").__name__ == "RReinforceEntropy"


@pytest.mark.parametrize("algorithm,options,refused", [
    ("r_ac", {"weight_form": "centred"}, "weight_form"),
    ("r_ac", {"weight_form": "alg1"}, "weight_form"),
    ("reinforce_baseline", {"weight_form": "centred"}, "weight_form"),
    ("r_reinforce", {"lr_critic": 0.01}, "lr_critic"),
    ("r_reinforce", {"critic_hidden": 64}, "critic_hidden"),
    ("r_reinforce_entropy", {"lr_critic": 0.01}, "lr_critic"),
    ("r_reinforce_entropy", {"variant": "authors"}, "variant"),    # a registered subclass has no variants
    ("r_reinforce", {"variant": "authors", "weight_form": "exact"}, "weight_form"),   # the authors' own weight
    ("r_ac", {"reward_sign": -1.0}, "reward_sign"),
    ("r_ac", {"entropy_coef": 0.1}, "entropy_coef"),
    ("r_reinforce", {"entropy_coef": 0.1}, "entropy_coef"),
])
def test_a_parameter_the_algorithm_does_not_use_is_refused(algorithm, options, refused):
    with pytest.raises(ValueError, match=f"{algorithm} does not use {refused} .*would do nothing"):
        make_agents(algorithm, 4, 2, 16, **options)


def test_the_parameters_an_algorithm_uses_are_accepted():
    make_agents("r_reinforce", 4, 2, weight_form="centred", lr_critic=None)     # None: not given
    make_agents("r_ac", 4, 2, variant="authors", reward_sign=-1.0, lr_critic=0.01, critic_hidden=32)
    assert type(make_agents("r_reinforce", 4, 2, variant="authors")).__name__ == "AuthorsReinforce"
    assert type(make_agents("reinforce_baseline", 4, 2, variant="authors", lr_critic=0.01)).__name__ \
        == "AuthorsReinforceBaseline"
    for form in ("exact", "exact_whole"):
        make_agents("r_reinforce", 4, 2, weight_form=form, variant="paper")
    with pytest.raises(ValueError, match="variant must be one of"):
        make_agents("r_reinforce", 4, 2, variant="other")
    make_agents("r_reinforce_entropy", 4, 2, weight_form="centred", entropy_coef=0.1)
    with pytest.raises(ValueError, match="entropy_coef must be finite and >= 0"):
        make_agents("r_reinforce_entropy", 4, 2, entropy_coef=-1.0)


def test_a_sweep_group_parameter_the_algorithm_does_not_use_is_refused():
    preset = presets.load_preset("quick")
    preset["envs"]["CartPole"]["groups"]["r_ac"]["parameters"] = {"entropy_coef": 0.1}
    spec = engine.group_specs(preset, ["CartPole"], ["r_ac"])[0]
    with pytest.raises(ValueError, match="r_ac does not use entropy_coef"):
        engine.make_agents_for(spec)


def cartpole_returns(agents, episodes, seed):
    env = gym.make("CartPole-v1", max_episode_steps=200)
    obs, _ = env.reset(seed=seed)
    returns, entropies = [], []
    while len(returns) < episodes:
        a = int(agents.act(obs[None])[0])
        obs, r, term, trunc, _ = env.step(a)
        agents.observe([r], obs[None], [term], [trunc])
        if term or trunc:
            returns.append(float(agents.last_episode_return[0]))
            entropies.append(float(agents.metrics["entropy"][0]))
            obs, _ = env.reset()
    return np.array(returns), np.array(entropies)


def test_entropy_coef_zero_is_r_reinforce_step_for_step():
    one = make_agents("r_reinforce", 4, 2, 16, beta=-0.1, lr_actor=0.01, seed=3)
    two = make_agents("r_reinforce_entropy", 4, 2, 16, beta=-0.1, lr_actor=0.01, seed=3)
    r1, _ = cartpole_returns(one, 30, seed=3)
    r2, _ = cartpole_returns(two, 30, seed=3)
    assert np.array_equal(r1, r2) and torch.equal(one.actor.flat, two.actor.flat)


def test_the_entropy_bonus_keeps_the_policy_more_random():
    """REINFORCE (beta = 0) on seed 2: over episodes 101-150 the mean policy entropy (metrics) is
    ~0.55 without the bonus and ~0.69 (= log 2, uniform) with entropy_coef 20 (measured here)."""
    plain = make_agents("r_reinforce_entropy", 4, 2, 16, beta=0.0, lr_actor=0.01, seed=2)
    bonus = make_agents("r_reinforce_entropy", 4, 2, 16, beta=0.0, lr_actor=0.01, seed=2, entropy_coef=20.0)
    _, h_plain = cartpole_returns(plain, 150, seed=2)
    _, h_bonus = cartpole_returns(bonus, 150, seed=2)
    assert h_bonus[-50:].mean() > h_plain[-50:].mean() + 0.1, (h_bonus[-50:].mean(), h_plain[-50:].mean())


def test_r_reinforce_entropy_learns_cartpole():
    """beta = -0.1, alpha = 0.01, entropy_coef 0.01, seed 1 (as test_learning's R-REINFORCE): the
    20-episode average return passes 150 within 300 episodes."""
    agents = make_agents("r_reinforce_entropy", 4, 2, 16, beta=-0.1, lr_actor=0.01, seed=1, entropy_coef=0.01)
    returns, _ = cartpole_returns(agents, 300, seed=1)
    average = np.convolve(returns, np.ones(20) / 20, mode="valid")
    print(f"20-episode average first > 150 at episode {int(np.argmax(average > 150)) + 20 if (average > 150).any() else None}")
    assert returns[:20].mean() < 50 and (average > 150).any()


def test_r_reinforce_entropy_runs_in_rsrl_sweep_and_is_kept_whole_on_ray(tmp_path):
    config = tmp_path / "entropy.json"
    config.write_text(json.dumps({
        "seeds": 2, "train_episodes": 12, "test_episodes": 6, "selection_window": 5, "moving_average": 5,
        "checkpoint_every": 4,
        "envs": {"CartPole": {"groups": {"r_reinforce_entropy": {
            "betas": [0.0, -0.1], "lrs": [0.01], "parameters": {"entropy_coef": 0.01}}}}}}))
    out = tmp_path / "run"
    parser = argparse.ArgumentParser()
    sweep.add_arguments(parser)
    args = parser.parse_args(["--quick", "--config", str(config), "--algorithm", "r_reinforce_entropy",
                              "--out", str(out), "--progress-period", "0"])
    assert sweep.main(args) == 0
    with open(out / "table.csv") as f:
        rows = list(csv.DictReader(f))
    assert {r["algorithm"] for r in rows} == {"r_reinforce_entropy"} and len(rows) == 2 * 2 * 7
    preset = sweep.build_preset(args)[1]
    specs = engine.group_specs(preset, ["CartPole"], ["r_reinforce_entropy", "r_ac"])
    agents = engine.make_agents_for(specs[0])
    assert agents.entropy_coef == 0.01 and agents.algorithm == "r_reinforce_entropy"
    shards = ray_sweep.plan_shards(specs, 1)     # episodic updates: kept whole, r_ac cut per seed
    assert [(s.group.algorithm, s.seeds) for s in shards] == [("r_reinforce_entropy", 2), ("r_ac", 1), ("r_ac", 1)]
