"""A group's agents split into shards: chunks of its seed indices, and parts of its betas with
different training budgets. Each shard is the group's spec restricted to those agents (the same
seeds, lrs and betas), run by engine.run_group; merge_group puts the shards' rows back in the
group's agent order and writes the group folder a whole run writes.

`rsrl sweep --ray` runs shards as Ray tasks (ray_sweep.py); a local sweep runs the budget parts
of a group one after another (run_in_budget_shards), so that a batch stops at its own budget.
"""
from __future__ import annotations

import dataclasses
import math
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from .engine import Checkpointer, GroupSpec, atomic_savez, atomic_write_json


@dataclass(frozen=True)
class Shard:
    group: GroupSpec
    first_seed: int   # seed indices [first_seed, first_seed + seeds) of the group
    seeds: int
    betas: Optional[Tuple[float, ...]] = None   # only these betas (one training budget); None: all

    @property
    def name(self) -> str:
        seeds = f"seeds-{self.first_seed:03d}-{self.first_seed + self.seeds - 1:03d}"
        return seeds + (f"-betas-{'_'.join(f'{b:g}' for b in self.betas)}" if self.betas is not None else "")

    @property
    def key(self) -> str:
        return f"{self.group.name}/{self.name}"

    @property
    def spec(self) -> GroupSpec:
        """The group's spec for these seed indices (and betas) only: the same agent seeds. The
        group's selection agents (seeds base_seed + SELECTION_SEED_OFFSET + j) of these betas go with
        the first seed chunk."""
        return dataclasses.replace(self.group, seeds=self.seeds, base_seed=self.group.base_seed + self.first_seed,
                                   selection_seeds=self.group.selection_seeds if self.first_seed == 0 else 0,
                                   betas=list(self.betas) if self.betas is not None else self.group.betas)


# The REINFORCE family updates the agents whose episodes end at the same step in one pass over
# their episodes padded to the longest, and the BLAS reduction over that padded length rounds
# differently for ~3 % of the lengths: an agent's bits depend on which other agents share its
# batch. Measured: the quick preset's r_reinforce group cut into 2 shards first differs at
# training episode 315 (2 of 12 agents), while every r_ac shard (an update per step, no padding)
# stays identical. So these groups run whole, one shard each, and only the others are cut.
# Which algorithms these are is the algorithm's own flag (BatchedAgents.updates_every_step), so a
# registered algorithm file is sharded or not without an entry here.


def runs_whole(algorithm: str) -> bool:
    from rsrl_agent_node.algorithms import algorithm_class

    return not algorithm_class(algorithm).updates_every_step


def budget_classes(spec: GroupSpec) -> List[Tuple[float, ...]]:
    """The group's betas grouped by training budget (spec.episodes_for), longest budget first."""
    by: Dict[int, List[float]] = {}
    for beta in spec.betas:
        by.setdefault(spec.episodes_for(beta), []).append(float(beta))
    return [tuple(by[n]) for n in sorted(by, reverse=True)]


def plan_shards(specs: Sequence[GroupSpec], seeds_per_shard: int) -> List[Shard]:
    """Every group cut into chunks of `seeds_per_shard` seed indices (the last one may be
    smaller), and, where its betas train for different numbers of episodes, into one part per
    budget (budget_shards); the groups that runs_whole() names in one shard each."""
    if seeds_per_shard < 1:
        raise ValueError(f"--shard-seeds must be >= 1, got {seeds_per_shard}")
    shards = []
    for spec in specs:
        if runs_whole(spec.algorithm):
            shards.append(Shard(spec, 0, spec.seeds))
            continue
        for betas in _beta_parts(spec):
            shards += [Shard(spec, j0, min(seeds_per_shard, spec.seeds - j0), betas)
                       for j0 in range(0, spec.seeds, seeds_per_shard)]
    return shards


def _beta_parts(spec: GroupSpec) -> List[Optional[Tuple[float, ...]]]:
    classes = budget_classes(spec)
    return [None] if len(classes) == 1 else list(classes)


def budget_shards(spec: GroupSpec) -> Optional[List[Shard]]:
    """A group whose betas have different budgets (CartPole OAC: 5,000 episodes, the others 2,000),
    as one shard per budget, every seed; None if it has one budget or runs whole.

    One batch steps every agent until the longest budget ends, so the others' finished agents
    would be computed (and thrown away) for the rest of it: 3,000 of OAC's 5,000 episodes with 7x
    the agents that still learn. Split by budget, each batch stops at its own. An R-AC agent's
    arithmetic does not depend on its batch (see runs_whole), so the numbers are the same."""
    if runs_whole(spec.algorithm) or len(budget_classes(spec)) == 1:
        return None
    return [Shard(spec, 0, spec.seeds, betas) for betas in budget_classes(spec)]


def default_seeds_per_shard(specs: Sequence[GroupSpec], cpus: int) -> int:
    """About one shard per CPU in all: the groups that run whole take one CPU each, the others
    share the rest equally. No more shards than that: a batched step costs about the same for 6
    agents as for 12 on nets this small, so cutting a group further only adds overhead
    (bench_ray_sweep.py, the quick preset on these 2 cores: 0.90x and 1.01x the local time with
    whole groups, 1.14x and 1.16x with the R-AC group cut in two)."""
    cut = [s for s in specs if not runs_whole(s.algorithm)]
    if not cut:
        return max(s.seeds for s in specs)
    spare = max(1, cpus - (len(specs) - len(cut)))
    shards_per_group = max(1, math.ceil(spare / len(cut)))
    return max(1, math.ceil(max(s.seeds for s in cut) / shards_per_group))


def shard_rows(shard: Shard) -> np.ndarray:
    """The group's agent index of each of the shard's measuring agents, in the shard's own order
    (agents are keyed by lr, beta and seed index, so a shard of some betas maps as one of some seeds)."""
    index = {(a["lr"], a["beta"], a["seed_index"]): a["agent"] for a in shard.group.agents()}
    return np.array([index[(a["lr"], a["beta"], a["seed_index"] + shard.first_seed)] for a in shard.spec.agents()])


def shard_training_rows(shard: Shard) -> np.ndarray:
    """The group's training-agent index of each of the shard's training agents (measuring, then
    selection), in the shard's own order."""
    index = {(a["lr"], a["beta"], a["seed_index"]): a["agent"] for a in shard.group.selection_agents()}
    selection = [index[(a["lr"], a["beta"], a["seed_index"])] for a in shard.spec.selection_agents()]
    return np.concatenate([shard_rows(shard), np.array(selection, dtype=np.int64)]).astype(np.int64)


def run_shard_in(spec: GroupSpec, work: Path, progress=None, stop: Callable[[], bool] = lambda: False,
                 curves=None) -> Dict[str, Any]:
    """Train and test one shard (engine.run_group) in `work`, resuming what is there; its arrays."""
    from . import engine

    result = engine.run_group(spec, work, progress, stop, curves=curves)
    with np.load(work / "train_returns.npz") as z:
        stopped = z["stopped_at_episode"]
    return {"train_returns": result["train_returns"], "train_lengths": result["train_lengths"],
            "stopped_at_episode": stopped, "test_returns": result["test_returns"],
            "train_seconds": result["train_seconds"], "train_agent_steps": result["train_agent_steps"],
            "test_seconds": result["test_seconds"]}


def run_in_budget_shards(spec: GroupSpec, group_dir: Path, shards: Sequence[Shard], progress=None,
                         stop: Callable[[], bool] = lambda: False, curves=None) -> Dict[str, Any]:
    """A local run of budget_shards(spec), one after another in group_dir/parts/<shard>/ (each
    resumes as a group does); a finished shard is kept in group_dir/shards/ and its work folder
    removed. Returns the group as engine.run_group does."""
    results = []
    for shard in shards:
        path = shard_path(group_dir.parent, shard)
        if not path.is_file():
            work = group_dir / "parts" / shard.name
            save_shard(path, run_shard_in(shard.spec, work, progress, stop, curves))
            shutil.rmtree(work, ignore_errors=True)
        results.append(load_shard(path))
    shutil.rmtree(group_dir / "parts", ignore_errors=True)
    return merge_group(spec, shards, results, group_dir)


# ------------------------------------------------------------------ results
def shard_path(out: Path, shard: Shard) -> Path:
    return out / shard.group.name / "shards" / f"{shard.name}.npz"


def save_shard(path: Path, result: Dict[str, Any]) -> None:
    arrays = {k: np.asarray(v) for k, v in result.items() if k != "host"}
    atomic_savez(path, **arrays)


def load_shard(path: Path) -> Dict[str, Any]:
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def merge_group(spec: GroupSpec, shards: Sequence[Shard], results: Sequence[Dict[str, Any]],
                group_dir: Path) -> Dict[str, Any]:
    """Write the group folder of a finished local run from its shards; returns the group as run_group does."""
    K, N, L, E = spec.K, spec.max_train_episodes, len(spec.test_lengths), spec.test_episodes
    train = np.full((spec.K_train, N), np.nan)
    lengths = np.zeros((spec.K_train, N), dtype=np.int32)
    stopped = np.full(spec.K_train, -1, dtype=np.int64)
    test = np.full((K, L, E), np.nan)
    seen = np.zeros(spec.K_train, dtype=bool)
    for shard, r in zip(shards, results):
        rows = shard_training_rows(shard)
        n = r["train_returns"].shape[1]     # a shard of shorter budgets has fewer columns (NaN after)
        train[rows, :n], lengths[rows, :n] = r["train_returns"], r["train_lengths"]
        test[shard_rows(shard)] = r["test_returns"]
        stopped[rows] = r["stopped_at_episode"]
        seen[rows] = True
    if not seen.all():
        raise RuntimeError(f"{spec.name}: the shards cover {int(seen.sum())} of {spec.K_train} agents")
    train_seconds = float(sum(float(r["train_seconds"]) for r in results))    # summed over shards
    test_seconds = float(sum(float(r["test_seconds"]) for r in results))
    steps = int(sum(int(r["train_agent_steps"]) for r in results))
    atomic_savez(group_dir / "train_returns.npz", returns=train, lengths=lengths, stopped_at_episode=stopped)
    atomic_savez(group_dir / "test_returns.npz", returns=test)
    atomic_write_json(group_dir / "train_timing.json", {"train_seconds": train_seconds, "train_agent_steps": steps})
    atomic_write_json(group_dir / "test_timing.json", {"test_seconds": test_seconds, "test_episodes_total": K * L * E,
                                                       "shards": len(shards)})
    Checkpointer(group_dir).write({"phase": "done", "group": spec.name, "spec": spec.to_dict(),
                                   "lengths_done": L, "sharded": len(shards)})
    return {"spec": spec, "agents": spec.agents(), "selection_agents": spec.selection_agents(),
            "train_returns": train, "train_lengths": lengths,
            "test_returns": test, "train_seconds": train_seconds, "train_agent_steps": steps,
            "test_seconds": test_seconds}
