"""`rsrl sweep --ray [ADDRESS]`: the same sweep with its groups split into shards, run as Ray tasks.

A shard is one group restricted to a chunk [j0, j1) of its seed indices: the group's spec with
`seeds = j1 - j0` and `base_seed + j0`, i.e. the same agents (seed s = base_seed + j for every
lr and beta) in a smaller batch. Every random number an agent draws depends only on its seed
(engine.py), and an R-AC agent's arithmetic does not depend on its batch either, so its shard
ends bit for bit where the whole batch does; REINFORCE-family groups run whole (runs_whole says
why). Each shard is `engine.run_group` in a Ray task; the driver keeps every finished shard in
<out>/<group>/shards/, puts the shards' rows back in the group's agent order, and writes the
group folder a local run writes -- so table, curves, figures and report come from the same code.

Faults: a shard checkpoints in a scratch folder of the machine that runs it, so a retry there
(Ray retries a task whose worker died) resumes it; finished shards are never run again, and
Ctrl-C cancels the running shards and leaves a folder the same command resumes.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence

import numpy as np

from .engine import (
    Checkpointer,
    GroupSpec,
    _fmt,  # the sweep's own duration format (0m12s)
    atomic_savez,
    atomic_write_json,
    check_group_dir,
)
from .sweep import estimate_seconds

CLOSED_PROXY = "http://127.0.0.1:9"   # port 9 (discard) on loopback: refused, or at worst answered on loopback
LOCAL_ONLY = {
    # Ray's single-machine mode (its default on macOS and Windows): the node's IP is 127.0.0.1
    "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
    # HTTP to anywhere but loopback goes to a closed port on loopback: refused, nothing resolved
    "http_proxy": CLOSED_PROXY, "https_proxy": CLOSED_PROXY, "HTTP_PROXY": CLOSED_PROXY,
    "HTTPS_PROXY": CLOSED_PROXY, "no_proxy": "127.0.0.1,localhost", "NO_PROXY": "127.0.0.1,localhost"}
TASK_RETRIES = 3   # Ray reruns a shard whose worker died this many times before the sweep fails


@dataclass(frozen=True)
class Shard:
    group: GroupSpec
    first_seed: int   # seed indices [first_seed, first_seed + seeds) of the group
    seeds: int

    @property
    def name(self) -> str:
        return f"seeds-{self.first_seed:03d}-{self.first_seed + self.seeds - 1:03d}"

    @property
    def key(self) -> str:
        return f"{self.group.name}/{self.name}"

    @property
    def spec(self) -> GroupSpec:
        """The group's spec for these seed indices only (same agent seeds). The group's selection
        agents (seeds base_seed + SELECTION_SEED_OFFSET + j) go with its first shard."""
        return dataclasses.replace(self.group, seeds=self.seeds, base_seed=self.group.base_seed + self.first_seed,
                                   selection_seeds=self.group.selection_seeds if self.first_seed == 0 else 0)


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


def plan_shards(specs: Sequence[GroupSpec], seeds_per_shard: int) -> List[Shard]:
    """Every group cut into chunks of `seeds_per_shard` seed indices (the last one may be
    smaller); the groups that runs_whole() names in one shard each."""
    if seeds_per_shard < 1:
        raise ValueError(f"--shard-seeds must be >= 1, got {seeds_per_shard}")
    shards = []
    for spec in specs:
        chunk = spec.seeds if runs_whole(spec.algorithm) else seeds_per_shard
        shards += [Shard(spec, j0, min(chunk, spec.seeds - j0)) for j0 in range(0, spec.seeds, chunk)]
    return shards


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
    """The group's agent index of each of the shard's measuring agents, in the shard's own order."""
    index = {(a["lr"], a["beta"], a["seed_index"]): a["agent"] for a in shard.group.agents()}
    return np.array([index[(a["lr"], a["beta"], a["seed_index"] + shard.first_seed)] for a in shard.spec.agents()])


def shard_training_rows(shard: Shard) -> np.ndarray:
    """The group's training-agent index of each of the shard's training agents (measuring, then
    selection), in the shard's own order."""
    index = {(a["lr"], a["beta"], a["seed_index"]): a["agent"] for a in shard.group.selection_agents()}
    selection = [index[(a["lr"], a["beta"], a["seed_index"])] for a in shard.spec.selection_agents()]
    return np.concatenate([shard_rows(shard), np.array(selection, dtype=np.int64)]).astype(np.int64)


# ------------------------------------------------------------------ the task
def run_shard(spec: Dict[str, Any], scratch: str) -> Dict[str, Any]:
    """Train and test one shard (engine.run_group) in `scratch`, resuming what is there; returns
    its arrays. Runs in a Ray worker: it needs rsrl_research and its cores importable there."""
    import torch

    from . import engine

    torch.set_num_threads(1)
    work = Path(scratch)
    result = engine.run_group(GroupSpec(**spec), work)
    with np.load(work / "train_returns.npz") as z:
        stopped = z["stopped_at_episode"]
    shutil.rmtree(work, ignore_errors=True)   # the driver keeps the result
    return {"train_returns": result["train_returns"], "train_lengths": result["train_lengths"],
            "stopped_at_episode": stopped, "test_returns": result["test_returns"],
            "train_seconds": result["train_seconds"], "train_agent_steps": result["train_agent_steps"],
            "test_seconds": result["test_seconds"], "host": os.uname().nodename}


def _scratch_dir(shard: Shard) -> str:
    """Where the shard checkpoints on the machine that runs it: keyed by its configuration, so a
    retried task resumes and no other run can collide with it."""
    key = hashlib.sha256(json.dumps(shard.spec.to_dict(), sort_keys=True).encode()).hexdigest()[:16]
    return str(Path(tempfile.gettempdir()) / "rsrl-ray-shards" / f"{shard.group.name}-{shard.name}-{key}")


# ------------------------------------------------------------------ driver side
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
        train[rows], lengths[rows] = r["train_returns"], r["train_lengths"]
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


def _group_done(group_dir: Path) -> bool:
    progress = Checkpointer(group_dir).read()
    return progress is not None and progress.get("phase") == "done"


def connect(address: Optional[str]):
    """ray.init: the cluster at ADDRESS, or a local instance that stays on loopback.

    Call it before anything imports ray: Ray reads part of this environment at import time."""
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")   # Ray would report usage over the network
    if not address:
        # Without these, ray.init(_node_ip_address="127.0.0.1") still makes the node's IP the
        # machine's external one, its servers listen on every interface, and its head asks the
        # cloud metadata servers (HTTP to 169.254.169.254, DNS for metadata.google.internal)
        # which cloud it runs on. Ray's processes inherit this environment.
        os.environ.update(LOCAL_ONLY)
    import ray

    if address:
        return ray.init(address=address, log_to_driver=True)
    cpus = os.environ.get("RSRL_RAY_CPUS")   # workers of the local instance (default: every core)
    return ray.init(_node_ip_address="127.0.0.1", include_dashboard=False, log_to_driver=True,
                    num_cpus=int(cpus) if cpus else None)


def run(specs: Sequence[GroupSpec], out: Path, address: Optional[str], seeds_per_shard: Optional[int] = None,
        stop: Callable[[], bool] = lambda: False, say: Callable[[str], None] = lambda s: print(s, file=sys.stderr,
                                                                                               flush=True),
        poll: float = 0.5) -> Optional[List[Dict[str, Any]]]:
    """Run the groups' shards on Ray; returns the finished groups, or None if stopped (resumable)."""
    for spec in specs:
        check_group_dir(spec, out / spec.name)
    connect(address)
    import ray

    try:
        cpus = int(ray.cluster_resources().get("CPU", 1))
        per_shard = seeds_per_shard or default_seeds_per_shard(specs, cpus)
        shards = [s for s in plan_shards(specs, per_shard) if not _group_done(out / s.group.name)]
        cost = {s.key: estimate_seconds(s.spec) for s in shards}   # the progress and ETA weigh shards by it
        total = sum(cost.values())
        done = {s.key: load_shard(shard_path(out, s)) for s in shards if shard_path(out, s).is_file()}
        # the longest first, so that the last shard to start is a short one
        todo = sorted((s for s in shards if s.key not in done), key=lambda s: -cost[s.key])
        sizes = sorted({s.spec.K for s in shards})
        whole = sorted({s.group.name for s in shards if runs_whole(s.group.algorithm)})
        say(f"[ray] {len(ray.nodes())} node(s), {cpus} CPUs; {len(shards)} shards of {per_shard} seed(s)"
            + (f" ({', '.join(whole)} whole: its batched updates couple its agents)" if whole else "")
            + f", {'/'.join(map(str, sizes))} agents each; {len(done)} already done, {len(todo)} to run")
        task = ray.remote(max_retries=TASK_RETRIES, num_cpus=1)(run_shard)
        pending = {task.remote(s.spec.to_dict(), _scratch_dir(s)): s for s in todo}
        t0 = time.monotonic()
        finished_here = 0.0
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=poll)
            if stop():
                # No ray.cancel(force=True) here: racing a shard that is just finishing, it made
                # Ray's core worker abort the driver ("Tried to complete task that was not
                # pending"). ray.shutdown() below ends this job, and Ray stops a job's workers.
                say(f"[ray] stopped: {len(done)}/{len(shards)} shards are kept in {out}; "
                    "the same command resumes the rest")
                return None
            for ref in ready:
                shard = pending.pop(ref)
                result = ray.get(ref)
                save_shard(shard_path(out, shard), result)
                done[shard.key] = result
                finished_here += cost[shard.key]
                have = sum(cost[s.key] for s in shards if s.key in done)
                elapsed = time.monotonic() - t0
                left = total - have
                eta = elapsed * left / finished_here if finished_here else float("nan")
                say(f"[ray] {shard.group.name} {shard.name} ({shard.spec.K} agents) done on {result['host']} "
                    f"in {_fmt(float(result['train_seconds']) + float(result['test_seconds']))}: "
                    f"{len(done)}/{len(shards)} shards, {100.0 * have / total:.0f}% of the estimated work, "
                    f"elapsed {_fmt(elapsed)}, ETA {_fmt(eta)}")
    finally:
        ray.shutdown()
    groups = []
    from .claims import load_group

    for spec in specs:
        mine = [s for s in shards if s.group is spec]
        if not mine:   # finished before (by a local run or an earlier --ray run)
            groups.append(load_group(out / spec.name))
            continue
        groups.append(merge_group(spec, mine, [done[s.key] for s in mine], out / spec.name))
    return groups
