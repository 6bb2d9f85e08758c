"""`rsrl sweep`: batched == single-agent runs, the pipeline's files/figures/table, resume.

Pure in-process (no DDS). Runtime about 1 minute on 2 cores.
"""
from __future__ import annotations

import argparse
import copy
import csv

import numpy as np
import pytest
import torch

from rsrl_agent_node.algorithms import make_agents, parameters_of
from rsrl_env_node.vector_env import make_vector_env
from rsrl_research import claims as claims_report
from rsrl_research import engine as sweep_runner
from rsrl_research import figures, sweep
from rsrl_research import presets as sweep_presets

torch.set_num_threads(1)


def tiny_preset(train=12, test=8, seeds=2):
    p = copy.deepcopy(sweep_presets.PRESETS["quick"])
    p.update({"seeds": seeds, "train_episodes": train, "test_episodes": test, "selection_window": 5,
              "moving_average": 5, "checkpoint_every": 4})
    return p


def single_agent_run(spec, beta, lr, seed, episodes):
    """The authors' sequential loop for ONE agent: its own K=1 agent and its own 1-env VectorEnv."""
    env = make_vector_env(spec.env, 1, spec.max_episode_steps, spec.nominal_length, spec.length_convention,
                          seed=sweep_runner.TRAIN_ENV_OFFSET + seed)
    critic = {"lr_critic": lr * spec.critic_lr_ratio, "critic_hidden": spec.critic_hidden or None} \
        if "lr_critic" in parameters_of(spec.algorithm) else {}
    agent = make_agents(spec.algorithm, env.observation_size, env.num_actions, spec.hidden, beta=beta,
                        gamma=spec.gamma, lr_actor=lr, seed=seed, **critic)
    obs = env.reset()
    returns = []
    while len(returns) < episodes:
        a = agent.act(obs)
        obs, r, term, trunc = env.step(a.numpy())
        agent.observe(r, obs, term, trunc)
        if term[0] or trunc[0]:
            returns.append(float(agent.last_episode_return[0]))
            obs = env.reset()
    params = [agent.actor.flat.detach().clone()] + ([agent.critic.flat.detach().clone()] if agent.has_critic else [])
    return np.array(returns), params, agent


@pytest.mark.parametrize("algorithm", ["r_reinforce", "r_ac"])
def test_batched_sweep_equals_single_agent_runs(tmp_path, algorithm):
    preset = tiny_preset(train=15, test=6)
    spec, = sweep_runner.group_specs(preset, ["CartPole"], [algorithm])
    ckpt = sweep_runner.Checkpointer(tmp_path)
    result = sweep_runner.train_group(spec, ckpt)
    from rsrl_agent_node.algorithms import load

    trained = load(tmp_path / "trained.pt")
    assert spec.K == 2 * 3 * 2
    seeds = [r["seed"] for r in spec.agents()]
    for r in spec.agents():
        k = r["agent"]
        returns, params, agent = single_agent_run(spec, r["beta"], r["lr"], r["seed"], spec.train_episodes)
        np.testing.assert_array_equal(result["returns"][k], returns)
        torch.testing.assert_close(trained.actor.flat.detach()[k], params[0][0], atol=1e-5, rtol=0)
        if trained.has_critic:
            torch.testing.assert_close(trained.critic.flat.detach()[k], params[1][0], atol=1e-5, rtol=0)
        # testing: agent k's test returns do not depend on the batch either
        agent.train = False
        if k % 5 == 0:
            single = sweep_runner.evaluation_returns(agent, spec, [r["seed"]], 0)
            batched = sweep_runner.evaluation_returns(trained, spec, seeds, 0)
            np.testing.assert_array_equal(batched[k], single[0])
    # the selection agents (trained only) are single-agent runs of their own seeds too
    assert result["returns"].shape == (spec.K_train, spec.train_episodes) and spec.K_train > spec.K
    for r in spec.selection_agents()[::5]:
        returns, _, _ = single_agent_run(spec, r["beta"], r["lr"], r["seed"], spec.train_episodes)
        np.testing.assert_array_equal(result["returns"][r["agent"]], returns)


def test_test_returns_do_not_depend_on_chunking():
    spec, = sweep_runner.group_specs(tiny_preset(test=5), ["CartPole"], ["r_reinforce"])
    agents = sweep_runner.make_agents_for(spec)
    seeds = [r["seed"] for r in spec.agents()]
    a = sweep_runner.evaluation_returns(agents, spec, seeds, 6)
    b = sweep_runner.evaluation_returns(agents, spec, seeds, 6, max_envs=7)  # one agent per chunk
    np.testing.assert_array_equal(a, b)
    assert a.shape == (spec.K, 5) and np.all(a >= 1) and np.all(a <= spec.max_episode_steps)


def test_seed_derivation_is_deterministic_and_shared_across_configs():
    spec, = sweep_runner.group_specs(tiny_preset(seeds=3), ["CartPole"], ["r_ac"])
    rows = spec.agents()
    assert {r["seed"] for r in rows} == {0, 1, 2}
    assert all(r["seed"] == sweep_runner.derive_seed(spec.base_seed, r["seed_index"]) for r in rows)


def run_cli(argv):
    parser = argparse.ArgumentParser()
    sweep.add_arguments(parser)
    return sweep.main(parser.parse_args(argv))


def test_pipeline_produces_table_curves_figures_and_report(tmp_path):
    cfg = tmp_path / "cfg.json"
    cfg.write_text('{"seeds": 2, "train_episodes": 12, "test_episodes": 6, "selection_window": 5, '
                   '"moving_average": 5, "checkpoint_every": 4}')
    out = tmp_path / "run"
    assert run_cli(["--quick", "--config", str(cfg), "--out", str(out), "--progress-period", "0"]) == 0
    with open(out / "table.csv") as f:
        rows = list(csv.DictReader(f))
    specs = sweep_runner.group_specs(tiny_preset(), ["CartPole"])
    assert [s.algorithm for s in specs] == ["r_reinforce", "r_ac"]
    assert len(rows) == sum(s.K * len(s.test_lengths) for s in specs) == 2 * 12 * 7
    assert set(rows[0]) == set(claims_report.TABLE_COLUMNS)
    for s in specs:
        mine = [r for r in rows if r["algorithm"] == s.algorithm]
        assert sorted({float(r["pole_length"]) for r in mine}) == s.test_lengths
        assert {(float(r["beta"]), float(r["lr"]), int(r["seed_index"])) for r in mine} == \
            {(a["beta"], a["lr"], a["seed_index"]) for a in s.agents()}
        # exactly one selected lr per beta
        sel = {(float(r["beta"]), float(r["lr"])) for r in mine if r["selected"] == "1"}
        assert sorted(b for b, _ in sel) == sorted(s.betas)
        for r in mine:
            assert float(r["cvar_0.1"]) <= float(r["mean"]) + 1e-9 and int(r["n"]) == 6
    with np.load(out / "curves.npz") as z:
        assert z["cartpole_r_ac/train_returns"].shape == (12 + 12, 12)   # measuring + selection agents
        assert list(z["cartpole_r_ac/role"]) == ["measure"] * 12 + ["selection"] * 12
    for s in specs:
        for kind in ("tt", "ll", "bb"):
            data = (out / "figures" / f"run_{s.name}_{kind}.png").read_bytes()   # run label = the --out folder
            assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 1000
    report = (out / "report.md").read_text()
    for heading in ("Claim 1", "Claim 2", "Claim 3", "Learning-rate selection"):
        assert heading in report
    assert "Not measured" in report  # claim 2 needs Acrobot

    # the data behind each figure
    g = claims_report.load_group(out / "cartpole_r_reinforce")
    tt = figures.tt_data(g)
    assert list(tt) == sorted(g["spec"].betas)
    for d in tt.values():
        assert d["episode"].shape == d["mean"].shape == d["cvar_0.1"].shape == (12 + 6,)
        # the test segment starts once its moving average spans a full window (5): 4 points left out
        gap = ~np.isfinite(d["mean"])
        assert list(np.flatnonzero(gap)) == [12, 13, 14, 15] and d["n_train"] == 12
        ok = ~gap
        assert np.all(d["cvar_0.1"][ok] <= d["cvar_0.9"][ok] + 1e-9)
        assert np.all(d["cvar_0.9"][ok] <= d["mean"][ok] + 1e-9)  # lower-tail CVaR: the worst 90% <= mean
    ll = figures.ll_data(g)
    for d in ll.values():
        assert list(d["pole_length"]) == g["spec"].test_lengths and d["cvar_0.9"].shape == (7,)
    bb = figures.bb_data(g)
    assert list(bb) == [0.3, 0.5, 0.7]
    for d in bb.values():
        assert list(d["beta"]) == sorted(g["spec"].betas) and d["mean"].shape == (3,)
    # ll pooled mean = mean over the selected agents' test returns
    ks = claims_report.selected_agents(g, 0.0)
    assert ll[0.0]["mean"][3] == pytest.approx(g["test_returns"][ks, 3].mean())
    # the per-seed statistics the claims test, with their seed-bootstrap bands around them
    assert ll[0.0]["seed_mean"][3] == pytest.approx(g["test_returns"][ks, 3].mean(axis=1).mean())
    for d in ll.values():
        assert np.all(d["seed_mean_low"] <= d["seed_mean"] + 1e-9) and np.all(d["seed_mean"] <= d["seed_mean_high"] + 1e-9)


def test_resume_after_interruption_gives_the_same_result(tmp_path):
    preset = tiny_preset(train=14, test=5)
    spec, = sweep_runner.group_specs(preset, ["CartPole"], ["r_ac"])
    straight = sweep_runner.run_group(spec, tmp_path / "straight")
    with pytest.raises(sweep_runner.Interrupted):
        sweep_runner.run_group(spec, tmp_path / "resumed", stop_after_episodes=5)
    assert (tmp_path / "resumed" / "progress.json").is_file()
    calls = {"n": 0}

    def stop_in_testing():  # a second interruption, during the test phase
        calls["n"] += 1
        return (tmp_path / "resumed" / "test_returns.npz").is_file()

    with pytest.raises(sweep_runner.Interrupted):
        sweep_runner.run_group(spec, tmp_path / "resumed", stop=stop_in_testing)
    resumed = sweep_runner.run_group(spec, tmp_path / "resumed")
    np.testing.assert_array_equal(straight["train_returns"], resumed["train_returns"])
    np.testing.assert_array_equal(straight["test_returns"], resumed["test_returns"])
    from rsrl_agent_node.algorithms import load

    a, b = load(tmp_path / "straight" / "trained.pt"), load(tmp_path / "resumed" / "trained.pt")
    assert torch.equal(a.actor.flat, b.actor.flat) and torch.equal(a.critic.flat, b.critic.flat)


def test_a_different_configuration_in_the_same_out_is_refused(tmp_path):
    spec, = sweep_runner.group_specs(tiny_preset(train=3, test=2), ["CartPole"], ["r_reinforce"])
    sweep_runner.run_group(spec, tmp_path)
    other = copy.deepcopy(spec)
    other.train_episodes = 4
    with pytest.raises(ValueError, match="different configuration"):
        sweep_runner.run_group(other, tmp_path)


def test_bad_configuration_is_a_clear_error():
    p = tiny_preset()
    p["envs"]["CartPole"]["test_lengths"] = [0.2, 0.3]
    with pytest.raises(ValueError, match="nominal length"):
        sweep_runner.group_specs(p, ["CartPole"])
    with pytest.raises(ValueError, match="not in the preset"):
        sweep_runner.group_specs(tiny_preset(), ["CartPole"], ["reinforce_baseline"])


def test_flags_select_the_other_conventions_and_the_paper_preset_matches_the_protocol():
    parser = argparse.ArgumentParser()
    sweep.add_arguments(parser)
    name, preset = sweep.build_preset(parser.parse_args(["--max-episode-steps", "500", "--length-convention",
                                                         "consistent", "--seeds", "3"]))
    specs = sweep_runner.group_specs(preset, ["CartPole", "Acrobot"])
    assert name == "paper" and all(s.max_episode_steps == 500 and s.length_convention == "consistent"
                                   and s.seeds == 3 for s in specs)
    paper = {s.name: s for s in sweep_runner.group_specs(sweep_presets.load_preset("paper"))}
    assert set(paper) == {"cartpole_r_reinforce", "cartpole_r_ac", "acrobot_r_reinforce",
                          "acrobot_reinforce_baseline", "acrobot_r_ac"}
    for s in paper.values():
        assert (s.max_episode_steps, s.train_episodes, s.test_episodes, s.seeds, s.gamma) == (200, 2000, 1000, 10, 0.99)
        assert s.length_convention == "paper" and s.hidden == (16 if s.env == "CartPole" else 64)
    assert paper["cartpole_r_reinforce"].lrs == [0.001, 0.003, 0.005, 0.007, 0.01]
    assert paper["acrobot_r_ac"].lrs == [0.0003, 0.0005, 0.0007, 0.001]
    assert paper["cartpole_r_ac"].betas == [0.0, -0.001, 0.001, -0.005, 0.005, -0.01, 0.01]
    assert paper["acrobot_r_ac"].betas == [0.0, -0.001, -0.01, 0.005, 0.1]
    assert paper["cartpole_r_reinforce"].test_lengths == [0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8]
    assert paper["acrobot_r_reinforce"].test_lengths == [0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3]


def test_the_eta_follows_the_slowest_agent():
    """The batch steps until its slowest agent is done: 90% of all episodes but the slowest agent
    at 50% after 10 s leaves about 10 s, not 1 s."""
    import io

    from rsrl_research.engine import SweepProgress

    out = io.StringIO()
    progress = SweepProgress(stream=out, period=0.0)
    progress("g train", 90, 100, 1000, 10.0, slowest=0.5)
    progress("g test", 90, 100, 1000, 10.0)
    first, second = out.getvalue().splitlines()
    assert "slowest agent 50%" in first and first.endswith("ETA 0m10s"), first
    assert second.endswith("ETA 0m01s"), second


def test_plan_prints_a_named_presets_plan_and_starts_nothing(tmp_path, capsys):
    out = tmp_path / "planned"
    assert run_cli(["--preset", "quick", "--env", "CartPole", "--algorithm", "r_reinforce", "--plan",
                    "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "cartpole_r_reinforce:" in err and "this plan takes roughly" in err and "without --plan" in err
    assert not out.exists()      # nothing trained, nothing written
    # without --plan the same command starts (here: refused for a bad flag, so nothing runs long)
    assert run_cli(["--preset", "quick", "--env", "CartPole", "--algorithm", "nonexistent", "--out", str(out)]) == 2
