"""Claim 3 as survival data (who reaches the threshold, and how soon, never one number mixing both),
Holm's correction across a claim's items, Wilson intervals. Synthetic data, pure numpy, < 1 s."""
import dataclasses
import math

import numpy as np
import pytest

from rsrl_research import claims, inference
from rsrl_research.authors_plot import authors_training_curves, first_crossing
from rsrl_research.engine import GroupSpec
from rsrl_research.survival import episodes_to_threshold, failure_fraction, reached_by_curve


def test_holm_adjusts_step_down_and_skips_untested_items():
    # sorted 0.005, 0.01, 0.03, 0.04 -> x4 0.02, x3 0.03, x2 0.06, x1 0.04 -> running max 0.06
    adjusted = inference.holm([0.01, 0.04, 0.03, 0.005])
    np.testing.assert_allclose(adjusted, [0.03, 0.06, 0.06, 0.02])
    with_gap = inference.holm([0.01, float("nan"), 0.04])
    assert math.isnan(with_gap[1])
    np.testing.assert_allclose(with_gap[[0, 2]], [0.02, 0.04])
    assert list(inference.holm([0.6, 0.9])) == [1.0, 1.0]


def test_an_item_significant_alone_is_not_after_holm():
    """p = 0.03 passes at 0.05 alone; as one of four items its Holm p-value is 0.06 (or more)."""
    diff = {"estimate": 5.0, "low": 0.5, "high": 9.0}
    assert inference.verdict_word(diff, 0.03) == "supported"
    p_holm = inference.holm([0.03, 0.5, 0.6, 0.7])[0]
    assert p_holm == pytest.approx(0.12) and inference.verdict_word(diff, p_holm) == "n.s."
    assert inference.verdict_word({"estimate": -5.0}, 0.001) == "contradicted"
    assert inference.verdict_word({"estimate": -5.0}, 0.001, higher_is="contradicted") == "supported"


def test_bootstrap_p_value_inverts_the_percentile_interval():
    rng = np.random.default_rng(0)
    clear = inference.mean_difference(rng.normal(3.0, 1.0, 20))
    assert clear["low"] > 0 and clear["p"] < 0.01
    null = inference.mean_difference(rng.normal(0.0, 1.0, 20))
    assert null["low"] < 0 < null["high"] and null["p"] > 0.05
    assert inference.mean_difference(np.zeros(10))["p"] == 1.0


def test_wilson_interval_of_five_in_ten():
    low, high = inference.wilson_interval(np.array(5), 10)
    assert float(low) == pytest.approx(0.2366, abs=1e-4) and float(high) == pytest.approx(0.7634, abs=1e-4)
    low0, high0 = inference.wilson_interval(np.array(0), 10)
    assert float(low0) == 0.0 and 0.25 < float(high0) < 0.35


def step_returns(first_episode, episodes=200, low=10.0, high=200.0):
    """A training curve at `low` that jumps to `high` at `first_episode` (never if None)."""
    x = np.full(episodes, low)
    if first_episode is not None:
        x[first_episode - 1:] = high
    return x


def convergence_group():
    """10 seeds. beta = 0: every seed jumps at episode 100. beta = -0.1: seeds 0-4 never learn,
    seeds 5-9 jump at episode 20: it fails on more seeds AND is faster on those that learn."""
    spec = GroupSpec(env="CartPole", algorithm="r_reinforce", hidden=16, betas=[0.0, -0.1], lrs=[0.01],
                     seeds=10, base_seed=0, train_episodes=200, test_episodes=5, test_lengths=[0.2, 0.5, 0.8],
                     nominal_length=0.5, max_episode_steps=200, length_convention="paper",
                     selection_window=10, moving_average=1, extreme_lengths=[0.2, 0.8], threshold=150.0)
    agents = spec.agents()
    train = np.stack([step_returns(100) if r["beta"] == 0.0 else step_returns(None if r["seed_index"] < 5 else 20)
                      for r in agents])
    return {"spec": spec, "agents": agents, "train_returns": train, "test_returns": np.full((spec.K, 3, 5), 100.0)}


def test_failures_and_speed_are_separate_items():
    g = convergence_group()
    c = claims.claim_convergence(g)
    r = next(r for r in c["rows"] if r["beta"] == -0.1)
    assert r["failure"]["never"] == 5 and r["failure"]["estimate"] == 0.5
    assert r["median_reached"] == 20.0 and r["reached"] == 5
    assert r["failure_diff"]["estimate"] == pytest.approx(0.5)
    assert r["speed_diff"]["estimate"] == pytest.approx(-80.0)
    assert r["failure_verdict"] == "contradicted" and r["speed_verdict"] == "supported"
    assert c["items"] == 2
    verdict = claims.verdict_convergence(c)
    assert "beta -0.1 reaches it sooner" in verdict and "beta -0.1 fails on more seeds" in verdict
    assert "Holm over 2 items" in verdict and "l = 0.5" in verdict
    # the old single number, never = train_episodes + 1, would have said "slower" by 5 x 181 - 5 x 80
    e = episodes_to_threshold(g["train_returns"], 150.0, 1)
    assert e[10:15].tolist() == [201] * 5


def test_reached_by_curve_counts_seeds_by_episode():
    first = np.array([20, 20, 50, 201, 201])       # 201: never in 200 episodes
    curve = reached_by_curve(first, 200)
    assert curve["fraction"][18] == 0.0 and curve["fraction"][19] == pytest.approx(0.4)
    assert curve["fraction"][49] == pytest.approx(0.6) and curve["fraction"][-1] == pytest.approx(0.6)
    assert np.all(curve["low"] <= curve["fraction"]) and np.all(curve["fraction"] <= curve["high"])
    f = failure_fraction(first, 200)
    assert (f["never"], f["seeds"], f["estimate"]) == (2, 5, pytest.approx(0.4))
    assert f["low"] < 0.4 < f["high"]


def test_the_authors_training_figure_reads_the_seed_mean_curve():
    """The paper reads claim 3 off its training figure: the seed-mean curve. Half of beta = -0.1's
    seeds never learn, so its mean curve (105 after episode 20) never reaches 150, while the
    project's items say: faster on the seeds that learn, and more failures. Both stand in the report."""
    g = convergence_group()
    curves = authors_training_curves(g)
    assert curves[0.0]["lr"] == 0.01 and curves[0.0]["end"] == pytest.approx(200.0)
    assert curves[-0.1]["curve"][-1] == pytest.approx(105.0)
    assert first_crossing(curves[0.0]["curve"], 150.0, 200) == 100
    assert first_crossing(curves[-0.1]["curve"], 150.0, 200) is None
    row = next(r for r in claims.claim_convergence(g)["rows"] if r["beta"] == -0.1)
    assert row["authors"] == {"beta": None, "beta_lr": 0.01, "zero": 100, "zero_lr": 0.01, "verdict": "later"}
    g.update(train_seconds=0.0, test_seconds=0.0, train_agent_steps=0)
    text = claims.report_markdown([g], "rsrl sweep (test)", None, {}, "paper")
    line = next(x for x in text.splitlines() if x.startswith("| cartpole_r_reinforce | -0.1 | 150 |"))
    assert "| contradicted |" in line and "| supported |" in line and line.endswith("| never (0.01) / 100 (0.01) | later |")


def test_the_figure_takes_the_lr_whose_curve_ends_highest():
    g = convergence_group()
    two = dataclasses.replace(g["spec"], lrs=[0.01, 0.02])
    agents = two.agents()
    # lr 0.02 learns at episode 50 but ends at 180; lr 0.01 learns at 100 and ends at 200
    train = np.stack([step_returns(100) if r["lr"] == 0.01 else step_returns(50, high=180.0) for r in agents])
    curves = authors_training_curves({"spec": two, "agents": agents, "train_returns": train})
    assert curves[0.0]["lr"] == 0.01 and sorted(curves[0.0]["per_lr"]) == [0.01, 0.02]
    assert first_crossing(curves[0.0]["per_lr"][0.02], 150.0, 200) == 50
