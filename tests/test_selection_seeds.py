"""`rsrl sweep`'s learning-rate selection on seeds of its own, per-beta training budgets, and the
authors preset's stop rule and variants. Pure in-process (no DDS); about 20 s on 2 cores."""
from __future__ import annotations

import argparse
import copy
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from rsrl_agent_node.algorithms import parameters_of
from rsrl_research import claims, engine, figures, presets, ray_sweep, run_data, sweep
from rsrl_research.group_spec import SELECTION_SEED_OFFSET

torch.set_num_threads(1)
REPO = Path(__file__).resolve().parents[1]


def tiny(algorithm="r_reinforce", **changes):
    p = copy.deepcopy(presets.PRESETS["quick"])
    p.update({"seeds": 2, "selection_seeds": 2, "train_episodes": 12, "test_episodes": 4, "selection_window": 5,
              "moving_average": 5, "checkpoint_every": 4})
    p.update(changes)
    spec, = engine.group_specs(p, ["CartPole"], [algorithm])
    return spec


def parse(argv):
    parser = argparse.ArgumentParser()
    sweep.add_arguments(parser)
    return sweep.build_preset(parser.parse_args(argv))[1]


def test_selection_agents_have_seeds_disjoint_from_the_measuring_ones():
    spec = tiny(seeds=3, selection_seeds=2, base_seed=5)
    measure, selection = spec.agents(), spec.selection_agents()
    assert spec.K == len(measure) == 2 * 3 * 3 and spec.K_train == spec.K + len(selection) == 2 * 3 * 5
    assert [r["agent"] for r in spec.training_agents()] == list(range(spec.K_train))   # measuring first
    assert {r["role"] for r in measure} == {"measure"} and {r["role"] for r in selection} == {"selection"}
    assert {r["seed"] for r in measure} == {5, 6, 7}
    assert {r["seed"] for r in selection} == {5 + SELECTION_SEED_OFFSET, 6 + SELECTION_SEED_OFFSET}
    # the same selection seed for every (lr, beta), as the measuring seeds: a common initialisation
    assert {(r["lr"], r["beta"]) for r in selection} == {(r["lr"], r["beta"]) for r in measure}
    with pytest.raises(ValueError, match="seeds must be <="):
        engine.validate(dataclasses.replace(spec, seeds=SELECTION_SEED_OFFSET + 1))
    # sharded (--ray): the selection agents go with the first shard, every training agent once
    r_ac = tiny("r_ac", seeds=3, selection_seeds=2)
    shards = ray_sweep.plan_shards([r_ac], 2)
    assert [s.spec.selection_seeds for s in shards] == [2, 0]
    rows = np.concatenate([ray_sweep.shard_training_rows(s) for s in shards])
    assert sorted(rows.tolist()) == list(range(r_ac.K_train))
    full = r_ac.training_agents()
    for s in shards:
        for local, k in zip(s.spec.training_agents(), ray_sweep.shard_training_rows(s)):
            assert (local["seed"], local["lr"], local["beta"], local["role"]) == \
                (full[k]["seed"], full[k]["lr"], full[k]["beta"], full[k]["role"])


def synthetic_group(spec, measure_best: float, selection_best: float):
    """train returns where the measuring agents do best at one lr and the selection agents at another."""
    rng = np.random.default_rng(0)
    rows = spec.training_agents()
    train = np.full((spec.K_train, spec.train_episodes), 50.0) + rng.normal(0, 1, (spec.K_train, spec.train_episodes))
    for r in rows:
        best = selection_best if r["role"] == "selection" else measure_best
        if r["lr"] == best:
            train[r["agent"]] += 30.0
    test = rng.integers(20, 200, (spec.K, len(spec.test_lengths), spec.test_episodes)).astype(float)
    return {"spec": spec, "agents": spec.agents(), "selection_agents": spec.selection_agents(),
            "train_returns": train, "test_returns": test, "train_seconds": 1.0, "test_seconds": 1.0,
            "train_agent_steps": 1}


def test_the_lr_is_chosen_on_the_selection_agents_and_the_report_shows_both():
    spec = tiny()
    low, high = sorted(spec.lrs)
    g = synthetic_group(spec, measure_best=low, selection_best=high)
    assert claims.select_lrs(g) == {b: high for b in spec.betas}
    summary = claims.selection_summary(g)
    assert all(d["lr"] == high and d["measuring_lr"] == low and d["disjoint"] for d in summary.values())
    assert summary[0.0]["scores"][high] > summary[0.0]["scores"][low] + 20
    # what the claims, the table and the figures use: the measuring agents at the selected lr
    ks = claims.selected_agents(g, 0.0)
    assert all(k < spec.K for k in ks) and all(g["agents"][k]["lr"] == high for k in ks)
    table = claims.tidy_rows(g)
    assert len(table) == spec.K * len(spec.test_lengths)
    assert {(r["lr"], r["selected"]) for r in table} == {(high, 1), (low, 0)}
    assert claims.claim_robustness(g)["rows"][0]["lr"] == high
    assert figures.tt_data(g)[0.0]["n_train"] == spec.train_episodes
    section = claims.report_markdown([g], "rsrl sweep --quick", None, {}, "quick").split(
        "## Learning-rate selection")[1].split("## Claim 1")[0]
    assert "lr the measuring seeds would choose" in section
    line = next(x for x in section.splitlines() if x.startswith("| cartpole_r_reinforce | 0 |"))
    cells = [c.strip() for c in line.split("|")[1:-1]]
    assert cells[2] == f"{high:g}" and cells[3].startswith("selection seeds (2)") and cells[4] == f"{low:g}"


def test_selection_seeds_0_chooses_on_the_measuring_seeds_as_before():
    spec = tiny(selection_seeds=0)
    assert spec.K_train == spec.K and spec.selection_agents() == [] and spec.training_agents() == spec.agents()
    low, high = sorted(spec.lrs)
    g = synthetic_group(spec, measure_best=low, selection_best=high)
    # the rule as it was: mean over seeds of the last-window average, ties -> smaller lr
    train, w = g["train_returns"], spec.selection_window
    old = {}
    for beta in spec.betas:
        score = {lr: train[[r["agent"] for r in spec.agents() if r["beta"] == beta and r["lr"] == lr], -w:].mean()
                 for lr in spec.lrs}
        old[beta] = max(sorted(score), key=lambda lr: score[lr])
    assert claims.select_lrs(g) == old == {b: low for b in spec.betas}
    assert not any(d["disjoint"] for d in claims.selection_summary(g).values())
    # a group dict without selection agents (a folder from before them) chooses the same way
    assert claims.select_lrs({k: v for k, v in g.items() if k != "selection_agents"}) == old
    assert "the measuring seeds themselves (selection_seeds 0)" in claims.report_markdown(
        [g], "rsrl sweep --quick", None, {}, "quick")


def test_a_per_beta_budget_trains_beta_0_longer_and_the_analysis_follows(tmp_path):
    preset = copy.deepcopy(presets.PRESETS["quick"])
    preset.update({"seeds": 2, "selection_seeds": 1, "train_episodes": 6, "test_episodes": 3, "selection_window": 3,
                   "moving_average": 3, "checkpoint_every": 2})
    group = preset["envs"]["CartPole"]["groups"]["r_ac"]
    group.update({"betas": [0.0, -0.01], "lrs": [0.001], "train_episodes_by_beta": {"0": 10, "0.5": 99}})
    spec, = engine.group_specs(preset, ["CartPole"], ["r_ac"])
    assert spec.train_episodes_by_beta == {"0.0": 10}      # keyed by str(float(beta)); betas not run dropped
    assert spec.max_train_episodes == 10 and list(spec.budgets()) == [10, 10, 6, 6, 10, 6]
    g = engine.run_group(spec, tmp_path / "run" / spec.name)
    train = g["train_returns"]
    assert train.shape == (spec.K_train, 10) and g["test_returns"].shape == (spec.K, 7, 3)
    long_rows = spec.budgets() == 10
    assert np.isfinite(train[long_rows]).all()
    assert np.isfinite(train[~long_rows, :6]).all() and np.isnan(train[~long_rows, 6:]).all()
    # an R-AC agent does not depend on its batch: beta -0.01's 6 episodes are those of a 6-episode run
    short = engine.run_group(dataclasses.replace(spec, train_episodes_by_beta={}), tmp_path / "short")
    np.testing.assert_array_equal(short["train_returns"][~long_rows], train[~long_rows, :6])
    np.testing.assert_array_equal(short["train_returns"][long_rows], train[long_rows, :6])
    # selection and last-window averages: each agent's own last episodes
    last = claims.last_window_average(train, 3)
    np.testing.assert_allclose(last[long_rows], train[long_rows, 7:10].mean(axis=1))
    np.testing.assert_allclose(last[~long_rows], train[~long_rows, 3:6].mean(axis=1))
    # claim 3 counts each beta's row up to its own budget; the tt figure spans it
    c3 = claims.claim_convergence(g)
    assert {r["beta"]: (r["budget"], len(r["curve"]["episode"])) for r in c3["rows"]} == {0.0: (10, 10), -0.01: (6, 6)}
    assert all(((r["first"] >= 1) & (r["first"] <= r["budget"] + 1)).all() for r in c3["rows"])
    # ... and compares beta -0.01 with beta 0 over the 6 episodes both had
    assert [r.get("horizon") for r in c3["rows"] if r["beta"] != 0.0] == [6]
    tt = figures.tt_data(g)
    assert tt[0.0]["n_train"] == 10 and tt[-0.01]["n_train"] == 6 and tt[-0.01]["episode"].shape == (6 + 3,)
    report = claims.report_markdown([g], "rsrl sweep", None, {}, "quick")
    assert "6 (beta 0: 10)" in report
    # curves.npz keeps the longer runs; a committed folder reads the NaN back
    out = tmp_path / "run"
    sweep.analyse([g], out, "rsrl sweep --quick", 1.0, "quick")
    with np.load(out / "curves.npz") as z:
        assert z[f"{spec.name}/train_returns"].dtype == np.int16
        assert list(z[f"{spec.name}/episodes"]) == list(spec.budgets())
    (out / "timing.json").write_text(json.dumps({"command": "rsrl sweep --quick"}))
    for name in ("specs.json", "table.csv", "curves.npz", "test_returns.npz", "timing.json"):
        (tmp_path / "committed").mkdir(exist_ok=True)
        (tmp_path / "committed" / name).write_bytes((out / name).read_bytes())
    back, = run_data.load_run(tmp_path / "committed")
    np.testing.assert_array_equal(back["train_returns"], train)
    assert claims.select_lrs(back) == claims.select_lrs(g)


def _folders_from_before_selection_agents():
    """Committed results folders whose curves.npz has no {group}/role (written before selection agents)."""
    found = []
    for curves in sorted((REPO / "results").glob("*/curves.npz")):
        with np.load(curves) as z:
            if not any(k.endswith("/role") for k in z.files) and (curves.parent / "timing.json").is_file():
                found.append(curves.parent)
    return found


def test_a_committed_folder_from_before_selection_agents_still_loads():
    old = _folders_from_before_selection_agents()
    if not old:
        pytest.skip("every committed results folder has selection agents now")
    g = run_data.load_run(old[0])[0]
    spec = g["spec"]
    assert spec.selection_seeds == 0 and spec.train_episodes_by_beta == {} and g["selection_agents"] == []
    assert g["train_returns"].shape == (spec.K, spec.train_episodes)
    assert set(claims.select_lrs(g)) == set(spec.betas)


def test_the_authors_preset_has_the_stop_rule_on_r_ac_only_and_asks_for_their_variant():
    authors = presets.load_preset("authors")
    assert all(g["variant"] == "authors" for e in authors["envs"].values() for g in e["groups"].values())
    for env, e in authors["envs"].items():
        for alg, g in e["groups"].items():
            if "variant" not in parameters_of(alg):   # the core has no authors' update for it yet: refused,
                with pytest.raises(ValueError, match=f"{alg} takes no variant"):   # with the reason
                    engine.group_specs(authors, [env], [alg])
                g["variant"] = "paper"                # (and run with the derived update for this check)
    specs = engine.group_specs(authors)
    assert all(s.variant == "authors" for s in specs if "variant" in parameters_of(s.algorithm))
    assert {s.name: s.cut_lr for s in specs} == {
        "cartpole_r_reinforce": -1, "cartpole_r_ac": 0, "acrobot_r_reinforce": -1,
        "acrobot_reinforce_baseline": -1, "acrobot_r_ac": 1}
    assert {s.name: s.variant for s in specs if s.algorithm == "r_ac"} == {
        "cartpole_r_ac": "authors", "acrobot_r_ac": "authors"}
    # the paper preset with --stop-rule on: every group, as before (it names no algorithms)
    assert all(s.cut_lr >= 0 for s in engine.group_specs(parse(["--stop-rule", "on"])))
    # both presets train CartPole's risk-neutral R-AC for 5,000 episodes, the other betas 2,000
    for name in ("paper", "authors"):
        spec, = engine.group_specs(presets.load_preset(name), ["CartPole"], ["r_ac"])
        assert spec.episodes_for(0.0) == 5000 and spec.episodes_for(-0.01) == 2000
        assert spec.selection_seeds == 10


@pytest.mark.parametrize("algorithm", ["r_reinforce", "reinforce_baseline"])
def test_the_authors_reinforce_is_made_with_their_variant(algorithm):
    if "variant" not in parameters_of(algorithm):
        pytest.skip(f"the algorithm core has no variant for {algorithm} yet")
    preset = presets.load_preset("authors")
    preset.update({"seeds": 1, "selection_seeds": 1, "train_episodes": 3, "test_episodes": 2})
    env = "CartPole" if algorithm in preset["envs"]["CartPole"]["groups"] else "Acrobot"
    spec, = engine.group_specs(preset, [env], [algorithm])
    assert spec.variant == "authors" and spec.cut_lr == -1     # their stop rule: R-AC only
    agents = engine.make_agents_for(spec)
    assert agents.K == spec.K_train
    assert type(agents).__name__.startswith("Authors")


def test_a_weight_form_the_authors_reinforce_would_ignore_is_refused():
    preset = presets.load_preset("authors")
    preset["weight_form"] = "exact"
    with pytest.raises(ValueError, match="weight_form 'exact' does nothing for r_reinforce variant 'authors'"):
        engine.group_specs(preset, ["CartPole"], ["r_reinforce"])
    engine.group_specs(preset, ["CartPole"], ["r_ac"])     # a group that never takes one is not refused
    preset["weight_form"] = "alg1"
    engine.group_specs(preset, ["CartPole"], ["r_reinforce"])


def test_the_flags_and_the_estimate():
    from rsrl_agent_node.algorithms.weights import WEIGHT_FORMS

    parser = argparse.ArgumentParser()
    sweep.add_arguments(parser)
    action = next(a for a in parser._actions if a.dest == "weight_form")
    assert list(action.choices) == list(WEIGHT_FORMS)
    paper = parse([])
    assert paper["selection_seeds"] == 10 and presets.load_preset("quick")["selection_seeds"] == 2
    spec, = engine.group_specs(parse(["--selection-seeds", "0"]), ["CartPole"], ["r_ac"])
    assert spec.selection_seeds == 0 and spec.K_train == spec.K
    spec, = engine.group_specs(parse(["--train-episodes", "300"]), ["CartPole"], ["r_ac"])
    assert spec.train_episodes_by_beta == {} and spec.max_train_episodes == 300
    specs = engine.group_specs(parse(["--preset", "authors", "--variant", "paper"]))
    assert {s.variant for s in specs} == {"paper"}
    # the estimate counts the selection agents and the longer budgets
    full, = engine.group_specs(presets.load_preset("paper"), ["CartPole"], ["r_ac"])
    plain = dataclasses.replace(full, selection_seeds=0, train_episodes_by_beta={})
    assert sweep.estimate_seconds(full) > 2 * sweep.estimate_seconds(plain) * 0.9
    assert sweep.calibrated_seconds(full, 1e-3, 0.0) == pytest.approx(2.5 * sweep.calibrated_seconds(plain, 1e-3, 0.0))
