"""`rsrl sweep --ray [ADDRESS]`: the same sweep with its groups split into shards, run as Ray tasks.

A shard (shards.py) is one group restricted to a chunk [j0, j1) of its seed indices: the group's
spec with `seeds = j1 - j0` and `base_seed + j0`, i.e. the same agents (seed s = base_seed + j for
every lr and beta) in a smaller batch; a group whose betas have different training budgets is cut
by budget too. Every random number an agent draws depends only on its seed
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

import hashlib
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence

from .engine import (
    Checkpointer,
    GroupSpec,
    _fmt,  # the sweep's own duration format (0m12s)
    check_group_dir,
)
from .shards import (  # noqa: F401  (plan_shards, shard_rows, ...: the shard API, also used from here)
    Shard,
    default_seeds_per_shard,
    load_shard,
    merge_group,
    plan_shards,
    run_shard_in,
    runs_whole,
    save_shard,
    shard_path,
    shard_rows,
    shard_training_rows,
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


# ------------------------------------------------------------------ the task
def run_shard(spec: Dict[str, Any], scratch: str) -> Dict[str, Any]:
    """Train and test one shard in `scratch` (shards.run_shard_in), resuming what is there; returns
    its arrays. Runs in a Ray worker: it needs rsrl_research and its cores importable there."""
    import torch

    torch.set_num_threads(1)
    work = Path(scratch)
    result = run_shard_in(GroupSpec(**spec), work)
    shutil.rmtree(work, ignore_errors=True)   # the driver keeps the result
    return {**result, "host": os.uname().nodename}


def _scratch_dir(shard: Shard) -> str:
    """Where the shard checkpoints on the machine that runs it: keyed by its configuration, so a
    retried task resumes and no other run can collide with it."""
    key = hashlib.sha256(json.dumps(shard.spec.to_dict(), sort_keys=True).encode()).hexdigest()[:16]
    return str(Path(tempfile.gettempdir()) / "rsrl-ray-shards" / f"{shard.group.name}-{shard.name}-{key}")


# ------------------------------------------------------------------ driver side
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
