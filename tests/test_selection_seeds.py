"""`rsrl sweep`'s selection agents: trained in the measuring agents' batch, on seeds of their own.
Pure in-process (no DDS); seconds."""
from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest
import torch

from rsrl_research import engine, presets, ray_sweep
from rsrl_research.group_spec import SELECTION_SEED_OFFSET

torch.set_num_threads(1)


def tiny(algorithm="r_reinforce", **changes):
    p = copy.deepcopy(presets.PRESETS["quick"])
    p.update({"seeds": 2, "selection_seeds": 2, "train_episodes": 12, "test_episodes": 4, "selection_window": 5,
              "moving_average": 5, "checkpoint_every": 4})
    p.update(changes)
    spec, = engine.group_specs(p, ["CartPole"], [algorithm])
    return spec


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
