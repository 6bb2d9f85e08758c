"""Update throughput of the batched algorithms core: agent-steps/s (act + observe, including
every update) for K = 1 and K = 64, for R-AC (an update every step) and R-REINFORCE (an update
at each agent's episode end), this code against a previous revision (default b710308, the
hand-derived core), measured alternately in fresh processes, with the ratio of each pair.

Synthetic loop, so only the agent is measured: observations are random, reward 1 per step and
each agent's episode ends with probability 1/50 per step (mean length 50; truncation and
termination both occur). Target (issue 28): K = 64 >= 0.8x the previous core.

    .venv/bin/python bench/bench_algorithms.py [--seconds 3] [--repeats 3] [--previous REV | --previous none]
"""
from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from previous import DEFAULT_PREVIOUS, REPO, add_to_path, measure_in_subprocess, source_tree  # noqa: E402


def measure(algorithm: str, K: int, seconds: float, obs_size=4, num_actions=2, hidden=16) -> dict:
    from rsrl_agent_node.algorithms import make_agents

    betas = np.linspace(-0.01, 0.01, K) if K > 1 else [-0.001]
    critic = {"lr_critic": 0.001} if algorithm == "r_ac" else {}
    ag = make_agents(algorithm, obs_size, num_actions, hidden, beta=betas, gamma=0.99,
                     lr_actor=0.001, seed=list(range(K)), **critic)
    rng = np.random.default_rng(0)
    obs = rng.standard_normal((K, obs_size))

    def step():
        nonlocal obs
        ag.act(obs)
        nxt = rng.standard_normal((K, obs_size))
        end = rng.random(K) < 1 / 50
        term = end & (rng.random(K) < 0.5)
        ag.observe(np.ones(K), nxt, term, end & ~term)
        obs = nxt

    for _ in range(50):  # warm-up
        step()
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for _ in range(20):
            step()
        n += 20
    dt = time.perf_counter() - t0
    return {"algorithm": algorithm, "K": K, "calls": n, "seconds": dt,
            "agent_steps_per_s": n * K / dt, "us_per_call": dt / n * 1e6,
            "updates": int(ag.updates_done.sum())}


def worker(args) -> None:
    import torch

    add_to_path(Path(args.src))
    torch.set_num_threads(1)
    print(json.dumps(measure(args.algorithm, args.K, args.seconds)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", default=str(REPO / "bench" / "out" / "algorithms.json"))
    ap.add_argument("--seconds", type=float, default=3.0, help="timed seconds per measurement")
    ap.add_argument("--repeats", type=int, default=3, help="alternating current/previous pairs per configuration")
    ap.add_argument("--previous", default=DEFAULT_PREVIOUS, help="git revision to compare with ('none': skip)")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--src", help=argparse.SUPPRESS)
    ap.add_argument("--algorithm", help=argparse.SUPPRESS)
    ap.add_argument("--K", type=int, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        return worker(args)
    script = Path(__file__).resolve()
    sides = {"current": source_tree(None)}
    if args.previous != "none":
        sides["previous"] = source_tree(args.previous)
    results = []
    for algorithm in ("r_ac", "r_reinforce"):
        for K in (1, 64):
            runs: dict = {side: [] for side in sides}
            for _ in range(args.repeats):
                for side, src in sides.items():      # alternate, so drift on the machine hits both
                    runs[side].append(measure_in_subprocess(
                        script, src, ["--algorithm", algorithm, "--K", str(K), "--seconds", str(args.seconds)]))
            row = {"algorithm": algorithm, "K": K}
            for side in sides:
                row[side] = statistics.median(r["agent_steps_per_s"] for r in runs[side])
                row[side + "_runs"] = [r["agent_steps_per_s"] for r in runs[side]]
            line = f"{algorithm:12s} K={K:3d}: current {row['current']:9.0f} agent-steps/s"
            if "previous" in sides:
                ratios = [c["agent_steps_per_s"] / p["agent_steps_per_s"] for c, p in zip(runs["current"], runs["previous"])]
                row["ratio"] = statistics.median(ratios)
                row["ratios"] = ratios
                line += (f" | previous ({args.previous}) {row['previous']:9.0f} | ratio {row['ratio']:.2f}x "
                         f"(pairs: {', '.join(f'{x:.2f}' for x in ratios)})")
            print(line, flush=True)
            results.append(row)
    targets = [{"name": f"{r['algorithm']} K=64 current vs previous", "ratio": r["ratio"], "target": 0.8,
                "met": r["ratio"] >= 0.8} for r in results if r["K"] == 64 and "ratio" in r]
    import torch
    out = {"benchmark": "algorithms", "torch": torch.__version__, "threads": 1,
           "python": platform.python_version(), "machine": platform.machine(), "previous": args.previous,
           "loop": "synthetic (random obs, reward 1, episode end p=1/50)", "seconds": args.seconds,
           "repeats": args.repeats, "results": results, "targets": targets}
    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
