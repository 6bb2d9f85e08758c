"""`rsrl compare` (rsrl_research.agent_compare): agent names, the seed bootstrap and the report files,
and one tiny end-to-end run over ROS (train two agents, evaluate them with the evaluator's sweep)."""
from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src" / "rsrl_research"))

from rsrl_research import agent_compare as ac  # noqa: E402


def test_agent_names():
    assert ac.parse_agent("sb3:PPO") == ac.AgentSpec("sb3", "PPO")
    assert ac.parse_agent("r_ac:-0.001") == ac.AgentSpec("rsrl", "r_ac", -0.001)
    assert ac.parse_agent("r_ac:-0.001").slug == "r_ac_betam0p001"
    for bad in ("sb3:SAC", "nope:0", "r_ac:abc"):
        with pytest.raises(ValueError, match="agent"):
            ac.parse_agent(bad)


def test_seed_bootstrap_resamples_seeds_not_episodes():
    # two seeds: one always 200, one always 10: the pooled mean is 105, and a resample of seeds
    # can only give 10, 105 or 200 -- an episode bootstrap would give a narrow interval around 105
    per_seed = [np.full(50, 200.0), np.full(50, 10.0)]
    estimate, low, high = ac.seed_bootstrap(per_seed, np.mean)
    assert estimate == 105.0 and low == 10.0 and high == 200.0
    same = [np.array([1.0, 2.0, 3.0])] * 5
    assert ac.seed_bootstrap(same, np.mean) == (2.0, 2.0, 2.0)


def test_summary_and_report_files(tmp_path):
    rng = np.random.default_rng(0)
    episodes = [{"agent": agent, "seed": seed, "pole_length": length, "run_id": 1, "env_id": i, "episode": 0,
                 "return": float(rng.uniform(0, 200) if agent == "a" else 200.0)}
                for agent in ("a", "b") for seed in range(3) for length in (0.4, 0.5) for i in range(10)]
    rows = ac.summarise(episodes, ["a", "b"], [0.4, 0.5])
    b = [r for r in rows if r["agent"] == "b"]
    assert all(r["mean"] == r["cvar_0.1"] == r["cvar_0.1_low"] == 200.0 for r in b)
    a = [r for r in rows if r["agent"] == "a"]
    assert all(r["cvar_0.1"] < r["cvar_0.9"] < r["mean"] and r["mean_low"] <= r["mean"] <= r["mean_high"] for r in a)
    args = argparse.Namespace(seeds=3, episodes=10, budget=100, max_episode_steps=200, lengths=[0.4, 0.5],
                              deterministic=False)
    timing = {"train": {"a": 1.0, "b": 2.0}, "eval": {"a": 3.0, "b": 4.0}, "reused": {"a": [0, 0], "b": [3, 3]}}
    ac.write_report(tmp_path, rows, episodes, ["a", "b"], args, "rsrl compare ...", timing)
    table = list(csv.DictReader(open(tmp_path / "table.csv")))
    assert len(table) == 4 and float(table[2]["mean"]) == 200.0
    assert len(list(csv.DictReader(open(tmp_path / "returns.csv")))) == len(episodes)
    report = (tmp_path / "report.md").read_text()
    assert "| b | 200.0 [200.0, 200.0] | 200.0 [200.0, 200.0] |" in report
    assert (tmp_path / "figures" / "comparison.png").stat().st_size > 10_000


@pytest.mark.ros
def test_compare_trains_and_evaluates_through_the_evaluator(tmp_path):
    """One seed of R-REINFORCE (evaluated by agent_node) and of SB3 PPO (trained through rsrl_gym,
    evaluated by policy_node), a tiny budget: every episode the evaluator's sweep counted is in
    returns.csv, at the sweep's length, for both agents."""
    from rsrl_bringup.cli import main

    out = tmp_path / "out"
    code = main(["compare", "--agents", "r_reinforce:-0.1", "sb3:PPO", "--seeds", "1", "--budget", "300",
                 "--lengths", "0.6", "--episodes", "3", "--max-episode-steps", "50",
                 "--work", str(tmp_path / "work"), "--out", str(out)])
    assert code == 0
    returns = list(csv.DictReader(open(out / "returns.csv")))
    assert {(r["agent"], float(r["pole_length"])) for r in returns} == {
        (agent, 0.6) for agent in ("r_reinforce beta=-0.1", "sb3 PPO")}
    assert len(returns) == 2 * 3
    assert all(1 <= float(r["return"]) <= 50 for r in returns)
    assert (out / "figures" / "comparison.png").exists()
