"""Update throughput of the batched algorithms core: agent-steps/s (act + observe, including
every update) for K = 1 and K = 64, for R-AC (an update every step) and R-REINFORCE (an update
at each agent's episode end), and the per-agent speedup K=64 vs K=1.

Synthetic loop, so only the agent is measured: observations are random, reward 1 per step and
each agent's episode ends with probability 1/50 per step (mean length 50; truncation and
termination both occur). Runs in well under 2 minutes on 2 cores.

    .venv/bin/python bench/bench_algorithms.py [--json bench/out/algorithms.json] [--seconds 4]
"""
from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO / "src" / "rsrl_agent_node"), str(REPO / "src" / "rsrl_common")]
from rsrl_agent_node.algorithms import make_agents  # noqa: E402


def measure(algorithm: str, K: int, seconds: float, obs_size=4, num_actions=2, hidden=16) -> dict:
    betas = np.linspace(-0.01, 0.01, K) if K > 1 else [-0.001]
    ag = make_agents(algorithm, obs_size, num_actions, hidden, beta=betas, gamma=0.99,
                     lr_actor=0.001, lr_critic=0.001, seed=list(range(K)))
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", default=str(REPO / "bench" / "out" / "algorithms.json"))
    ap.add_argument("--seconds", type=float, default=4.0, help="timed seconds per configuration")
    args = ap.parse_args()
    torch.set_num_threads(1)
    results, speedup = [], {}
    for algorithm in ("r_ac", "r_reinforce"):
        row = {}
        for K in (1, 64):
            r = measure(algorithm, K, args.seconds)
            results.append(r)
            row[K] = r["agent_steps_per_s"]
            print(f"{algorithm:12s} K={K:3d}: {r['agent_steps_per_s']:10.0f} agent-steps/s "
                  f"({r['us_per_call']:.0f} us per act+observe call, {r['updates']} updates)")
        speedup[algorithm] = row[64] / row[1]
        print(f"{algorithm:12s} per-agent speedup K=64 vs K=1: {speedup[algorithm]:.1f}x")
    out = {"benchmark": "algorithms", "torch": torch.__version__, "threads": torch.get_num_threads(),
           "python": platform.python_version(), "machine": platform.machine(),
           "loop": "synthetic (random obs, reward 1, episode end p=1/50)", "results": results,
           "speedup_per_agent_K64_vs_K1": speedup}
    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
