"""The authors' plot statistics (authors_plot.py) beside the project's, on small synthetic data.

Their "CVaR_a" is x[x <= np.quantile(x, a)].mean() of the pooled returns, and their curves take the
maximum over learning rates separately per length and per metric. Pure numpy, no ROS, < 1 s.
"""
import numpy as np
import pytest

from rsrl_eval_node.risk_metrics import cvar, cvar_conditional_mean
from rsrl_research import claims
from rsrl_research.authors_plot import AUTHORS_PLOT, authors_conditional_mean, authors_plot_table
from rsrl_research.engine import GroupSpec


def ninety_nine_failures():
    """1,000 episodes: 901 at the cap 200, 99 failures (90 at 86, 9 at 90; their sum 8,550)."""
    return np.r_[np.full(901, 200.0), np.full(90, 86.0), np.full(9, 90.0)]


def test_fewer_than_ten_percent_failures_make_their_cvar_the_plain_mean():
    x = ninety_nine_failures()
    assert authors_conditional_mean(x, 0.1) == pytest.approx(188.75)        # = x.mean(): 0.1-quantile is 200
    assert x.mean() == pytest.approx(188.75)
    assert float(cvar(x, 0.1)) == pytest.approx(87.5)                          # (8,550 + 200) / 100
    # one failure more and their estimator jumps to the failures' mean; Acerbi-Tasche moves by 1.1
    y = np.r_[x[1:], 86.0]
    assert authors_conditional_mean(y, 0.1) == pytest.approx((8550 + 86) / 100)
    assert float(cvar(y, 0.1)) == pytest.approx((8550 + 86) / 100)


def test_their_quantile_interpolates_so_it_is_not_the_eval_nodes_conditional_mean():
    """np.quantile([10..50], 0.9) = 46 keeps 10..40 (mean 25); the lower quantile VaR_0.9 = 50 keeps all."""
    x = np.array([10.0, 20.0, 30.0, 40.0, 50.0])
    assert authors_conditional_mean(x, 0.9) == pytest.approx(25.0)
    assert float(cvar_conditional_mean(x, 0.9)) == pytest.approx(30.0)
    assert float(cvar(x, 0.9)) == pytest.approx((10 + 20 + 30 + 40 + 50 * 0.5) / 4.5)


def two_lr_group(seeds=4, episodes=100):
    """lr 0.01: every episode 150. lr 0.02: 85 % at the cap, 15 % at 20 at l = 0.2 (mean 173, but their
    CVaR_0.1 = 20) and every episode 150 at l = 0.8. beta = -0.1 at lr 0.02 is 10 higher everywhere."""
    spec = GroupSpec(env="CartPole", algorithm="r_reinforce", hidden=16, betas=[0.0, -0.1], lrs=[0.01, 0.02],
                     seeds=seeds, base_seed=0, train_episodes=20, test_episodes=episodes, test_lengths=[0.2, 0.5, 0.8],
                     nominal_length=0.5, max_episode_steps=200, length_convention="paper",
                     selection_window=10, moving_average=10, extreme_lengths=[0.2, 0.8], threshold=150.0)
    agents = spec.agents()
    test = np.full((spec.K, 3, episodes), 150.0)
    bad = np.r_[np.full(85, 200.0), np.full(15, 20.0)]
    for r in agents:
        if r["lr"] == 0.02:
            test[r["agent"], 0] = np.resize(bad, episodes)
            test[r["agent"], 1] = 190.0
            if r["beta"] == -0.1:
                test[r["agent"], 0] = np.minimum(test[r["agent"], 0] + 10, 200.0)
    train = np.full((spec.K, spec.train_episodes), 180.0)
    for r in agents:               # both betas select lr 0.02 (higher training return)
        train[r["agent"]] += 5.0 if r["lr"] == 0.02 else 0.0
    return {"spec": spec, "agents": agents, "train_returns": train, "test_returns": test,
            "train_seconds": 0.0, "test_seconds": 0.0, "train_agent_steps": 0}


def test_the_max_over_lrs_is_taken_per_length_and_per_metric():
    g = two_lr_group()
    table = authors_plot_table(g)
    zero = table[0.0]
    # l = 0.2: the mean picks lr 0.02 (173 > 150), CVaR_0.1 picks lr 0.01 (150 > 20): one point, two lrs
    assert zero["mean"][0] == pytest.approx(0.85 * 200 + 0.15 * 20) and zero["mean_lr"][0] == 0.02
    assert zero["cvar_0.1"][0] == pytest.approx(150.0) and zero["cvar_0.1_lr"][0] == 0.01
    # l = 0.5: lr 0.02 wins every metric; l = 0.8: a tie, the first lr of the grid
    assert list(zero["cvar_0.1_lr"]) == [0.01, 0.02, 0.01]
    assert zero["per_lr"][0.02]["cvar_0.1"][0] == pytest.approx(20.0)
    # the project's statistic at the selected lr (0.02 for both betas) sees the failures
    c = claims.claim_robustness(g)
    row = next(r for r in c["rows"] if r["pole_length"] == 0.2)
    assert row["lr"] == 0.02
    assert row["cvar_zero"]["estimate"] == pytest.approx(20.0)
    assert row["pooled_zero"]["estimate"] == pytest.approx(20.0)
    assert row["authors"]["zero"] == pytest.approx(150.0) and row["authors"]["zero_lr"] == 0.01
    # beta = -0.1 is 10 higher at lr 0.02 only: their plot's max over lrs picks 150 at lr 0.01 for both
    assert row["authors"]["beta"] == pytest.approx(150.0) and row["authors"]["verdict"] == "equal"
    assert row["diff"]["estimate"] == pytest.approx(10.0) and row["verdict"] == "supported"


def test_the_report_names_each_statistic_and_keeps_them_apart():
    g = two_lr_group()
    text = claims.report_markdown([g], "rsrl sweep (test)", None, {}, "paper")
    assert f"## The authors' plot, {AUTHORS_PLOT}" in text
    assert "authors' plot)" not in text                  # the old, wrong label of the pooled Acerbi-Tasche CVaR
    assert "pooled CVaR_0.1 (Acerbi-Tasche" in text and "seed-mean CVaR_0.1" in text
    # their table names the lr of each metric where they differ (l = 0.2), one lr where they agree
    assert "| 0 | 173.0 (lr 0.02) / 150.0 (lr 0.01) / 173.0 (lr 0.02) | 190.0 / 190.0 / 190.0 (lr 0.02) |" in text
    verdict = next(line for line in text.splitlines() if line.startswith("**cartpole_r_reinforce: "))
    assert "seed-mean CVaR_0.1" in verdict and "Holm over 2" in verdict and "l = 0.2 (beta -0.1)" in verdict


def test_pooled_cvar_on_counts_is_the_acerbi_tasche_cvar_of_the_pooled_returns():
    rng = np.random.default_rng(3)
    a = rng.integers(8, 201, (6, 50)).astype(float)
    b = np.minimum(a + rng.integers(0, 30, a.shape), 200.0)
    one = claims.pooled_cvar_difference(a, None)
    assert one["estimate"] == pytest.approx(float(cvar(a.ravel(), 0.1)), rel=1e-12)
    assert one["low"] <= one["estimate"] <= one["high"]
    diff = claims.pooled_cvar_difference(b, a)
    assert diff["estimate"] == pytest.approx(float(cvar(b.ravel(), 0.1) - cvar(a.ravel(), 0.1)), rel=1e-12)
    assert diff["low"] > 0 and diff["p"] < 0.05
    same = claims.pooled_cvar_difference(a, a)
    assert same["estimate"] == 0.0 and same["p"] == 1.0


def test_acrobot_figures_name_the_first_link_not_a_pole():
    cartpole = two_lr_group()["spec"]
    assert cartpole.parameter_label() == "pole length l [m]"
    acrobot = GroupSpec(env="Acrobot", algorithm="r_reinforce", hidden=16, betas=[0.0], lrs=[0.01], seeds=1,
                        base_seed=0, train_episodes=5, test_episodes=5, test_lengths=[0.7, 1.0, 1.3],
                        nominal_length=1.0, max_episode_steps=200, length_convention="paper")
    assert acrobot.parameter_label() == "link 1 length l [m]"


def test_claim_4_compares_every_beta_at_the_nominal_length():
    """beta = -0.1 at lr 0.02 ends 5 higher at l = 0.5 on every seed: claim 4 (seed-mean CVaR_0.1 at the
    nominal length) says supported there, with the same +5 in the mean; at lr 0.01 nothing differs."""
    from rsrl_research import compare

    g = two_lr_group()
    for r in g["agents"]:
        if r["beta"] == -0.1 and r["lr"] == 0.02:
            g["test_returns"][r["agent"], 1] += 5.0
    c = claims.claim_nominal(g)
    row, = c["rows"]
    assert (row["pole_length"], row["beta"], row["lr"]) == (0.5, -0.1, 0.02)
    assert row["diff"]["estimate"] == pytest.approx(5.0) and row["verdict"] == "supported"
    assert row["mean_diff"]["estimate"] == pytest.approx(5.0)
    assert "SUPPORTED (seed-mean CVaR_0.1 at l = 0.5" in claims.verdict_nominal(c)
    items = compare.item_verdicts([g])
    assert items[("4 nominal", "cartpole_r_reinforce", "beta=-0.1")] == "supported"
    assert items[("4 nominal", "cartpole_r_reinforce", "beta=-0.1, lr 0.02")] == "supported"
    assert items[("4 nominal", "cartpole_r_reinforce", "beta=-0.1, lr 0.01")] == "n.s."
