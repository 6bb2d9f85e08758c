"""A group whose betas train for different numbers of episodes (CartPole OAC: 5,000, the others
2,000) runs as one batch per budget, so no batch keeps stepping agents that have finished. R-AC's
arithmetic per agent does not depend on its batch, so the split gives the whole batch's numbers
bit for bit. Whether to split is timed (sweep.plan_group): it pays for big batches only. Tiny
CartPole R-AC groups, in-process, no DDS; about 10 s on 2 cores."""
from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from rsrl_research import engine, presets, shards
from rsrl_research.sweep import _run_group_locally

torch.set_num_threads(1)


def r_ac_spec(by_beta):
    preset = copy.deepcopy(presets.PRESETS["quick"])
    preset.update({"seeds": 2, "selection_seeds": 1, "train_episodes": 8, "test_episodes": 4,
                   "selection_window": 4, "moving_average": 4, "checkpoint_every": 4})
    group = preset["envs"]["CartPole"]["groups"]["r_ac"]
    group.update({"betas": [0.0, -0.01, 0.01], "lrs": [0.001], "train_episodes_by_beta": by_beta})
    spec, = engine.group_specs(preset, ["CartPole"], ["r_ac"])
    return spec


def test_the_budgets_split_the_betas_longest_first():
    spec = r_ac_spec({"0.0": 16})
    assert shards.budget_classes(spec) == [(0.0,), (-0.01, 0.01)]
    parts = shards.budget_shards(spec)
    assert [p.spec.betas for p in parts] == [[0.0], [-0.01, 0.01]]
    assert [p.spec.max_train_episodes for p in parts] == [16, 8]
    rows = np.concatenate([shards.shard_training_rows(p) for p in parts])
    assert sorted(rows.tolist()) == list(range(spec.K_train))      # every agent once, selection agents too
    assert shards.budget_shards(r_ac_spec({})) is None               # one budget: one batch
    reinforce = engine.group_specs(copy.deepcopy(presets.PRESETS["paper"]), ["CartPole"], ["r_reinforce"])[0]
    assert shards.budget_shards(reinforce) is None                   # runs whole (its batch couples its agents)


def test_a_split_run_gives_the_whole_batchs_numbers(tmp_path):
    spec = r_ac_spec({"0.0": 16})
    whole = engine.run_group(spec, tmp_path / "whole")
    split = _run_group_locally(spec, tmp_path / "split" / spec.name, None, lambda: False, None, split=True)
    assert not (tmp_path / "split" / spec.name / "parts").exists()            # work folders removed
    assert sorted(p.name for p in (tmp_path / "split" / spec.name / "shards").iterdir()) == [
        "seeds-000-001-betas--0.01_0.01.npz", "seeds-000-001-betas-0.npz"]
    np.testing.assert_array_equal(split["train_returns"], whole["train_returns"])
    np.testing.assert_array_equal(split["train_lengths"], whole["train_lengths"])
    np.testing.assert_array_equal(split["test_returns"], whole["test_returns"])
    budgets = spec.budgets()
    assert np.isfinite(split["train_returns"]).sum(axis=1).tolist() == budgets.tolist()
    # the folder reads back as a finished group, and a second call does not train again
    again = _run_group_locally(spec, tmp_path / "split" / spec.name, None, lambda: pytest.fail("trained again"), None,
                               split=False)
    np.testing.assert_array_equal(again["test_returns"], whole["test_returns"])


def test_the_plan_splits_a_big_batch_and_keeps_a_small_one_whole():
    """A batched step costs a fixed overhead plus a part per agent. With 18 agents the overhead
    dominates: splitting into 6 + 12 adds steps and saves none, so the plan keeps the batch whole;
    when the per-agent part dominates (a 560-agent batch), stepping 2/3 of the agents for nothing
    costs more, and it splits. The step times are given here (the sweep times them on the machine)."""
    from rsrl_research.sweep import plan_group

    spec = r_ac_spec({"0.0": 16})
    def overhead(s):
        return 1e-3 + 1e-6 * s.K_train, 1e-3
    def per_agent(s):
        return 1e-5 + 1e-3 * s.K_train, 1e-3
    seconds, split = plan_group(spec, overhead)
    assert split is False and seconds > 0
    assert plan_group(spec, per_agent)[1] is True
    assert plan_group(r_ac_spec({}), per_agent)[1] is False        # one budget: nothing to split
