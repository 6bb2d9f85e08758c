"""The quick sweep preset on a local Ray instance (2 workers) vs the local batched run, same cores.

Runs `rsrl sweep --quick` twice into fresh folders: once locally (one process, each group one
batch of the algorithm core) and once with `--ray` (a local Ray instance on 127.0.0.1 with
--cpus workers; groups cut into shards of --shard-seeds seeds, default: about one shard per
CPU in all). Prints both wall times, their ratio (Ray / local: the overhead of Ray here, or its gain
when the shards use both cores), the shards used, and whether the two table.csv are identical.
Usage: source env.sh; python bench/bench_ray_sweep.py [--cpus 2] [--shard-seeds N] [--json bench/out/ray_sweep.json]
"""
from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# The sweep starts no ROS node, but like every benchmark this one keeps DDS on the machine, in
# a domain of its own, should anything it runs start rclpy.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
from rsrl_common.dds_domain import claim_for_session  # noqa: E402  (env.sh puts it on the path)

DOMAIN_CLAIM = claim_for_session("RSRL_BENCH_DOMAIN_ID")
REPO = Path(__file__).resolve().parents[1]


def timed_sweep(out: Path, *extra: str) -> tuple[float, str]:
    start = time.monotonic()
    done = subprocess.run([sys.executable, "-m", "rsrl_bringup.cli", "sweep", "--quick", "--out", str(out),
                           "--progress-period", "60", *extra], capture_output=True, text=True)
    wall = time.monotonic() - start
    if done.returncode != 0:
        raise RuntimeError(f"rsrl sweep {' '.join(extra)} exited {done.returncode}:\n{done.stderr[-3000:]}")
    return wall, done.stderr


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cpus", type=int, default=2, help="CPUs (workers) of the local Ray instance")
    parser.add_argument("--shard-seeds", type=int, help="seeds per shard (default: about one shard per CPU in all)")
    parser.add_argument("--json", default=str(REPO / "bench" / "out" / "ray_sweep.json"))
    args = parser.parse_args()
    os.environ["RSRL_RAY_CPUS"] = str(args.cpus)
    with tempfile.TemporaryDirectory(prefix="bench_ray_") as tmp:
        local_wall, _ = timed_sweep(Path(tmp) / "local")
        ray_args = ["--ray"] + (["--shard-seeds", str(args.shard_seeds)] if args.shard_seeds else [])
        ray_wall, log = timed_sweep(Path(tmp) / "ray", *ray_args)
        same = (Path(tmp) / "local" / "table.csv").read_text() == (Path(tmp) / "ray" / "table.csv").read_text()
        groups = json.loads((Path(tmp) / "local" / "timing.json").read_text())["groups"]
    plan = re.search(r"\[ray\] .*", log).group(0)
    shards = re.findall(r"\[ray\] (\S+ \S+) \((\d+) agents\) done on \S+ in (\S+):", log)
    ratio = ray_wall / local_wall
    print(f"quick preset, local batched: {local_wall:.1f} s; on Ray ({args.cpus} workers): {ray_wall:.1f} s; "
          f"Ray / local = {ratio:.2f}; tables identical: {same}")
    for name, g in groups.items():
        print(f"  local group {name}: {g['agents']} agents, {g['train_seconds'] + g['test_seconds']:.1f} s")
    print(plan)
    for name, agents, took in shards:
        print(f"  shard {name}: {agents} agents, {took}")
    result = {"local_seconds": local_wall, "ray_seconds": ray_wall, "ray_over_local": ratio,
              "cpus": args.cpus, "plan": plan, "tables_identical": same,
              "shards": [{"shard": n, "agents": int(a), "took": t} for n, a, t in shards],
              "local_groups": groups,
              "targets": [{"name": "ray_sweep: quick preset, table on Ray identical to local (1 = yes)",
                           "ratio": float(same), "target": 1.0, "met": same}]}
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.json}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
