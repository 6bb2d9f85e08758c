"""Learning on continuous control (issue 31 item 4's targets): Gaussian-policy R-AC, 10 seeds,
beta = 0 and a risk-averse beta, one step budget per agent, through the in-process loop (the core
calls the agent node makes over topics; all agents batched, each on its own environment).

Per (task, beta) it prints how many seeds reach the target 100-episode average return within the
budget ("reached"), the median env step at which they first do, and each seed's best 100-episode
average. Targets: InvertedPendulum >= 950 (of 1,000) within 300,000 steps on 8 of 10 seeds for
beta = 0 and one beta < 0; Pendulum >= -250 within 500,000 steps on 8 of 10.

    python bench/bench_continuous_learning.py [--task InvertedPendulum] [--seeds 10]
        [--betas 0 -0.01] [--steps 300000] [--json bench/out/continuous_learning.json]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]
for pkg in ("rsrl_common", "rsrl_agent_node", "rsrl_env_node"):
    sys.path.insert(0, str(REPO / "src" / pkg))

from rsrl_agent_node import local_loop  # noqa: E402
from rsrl_agent_node.algorithms import make_agents  # noqa: E402
from rsrl_common.env_spec import ALL_ENV_SPECS  # noqa: E402
from rsrl_env_node.env_kinds import make_env  # noqa: E402

WINDOW = 100
# task -> (target 100-episode average, step budget, R-AC settings chosen for it)
TASKS = {
    "InvertedPendulum": (950.0, 300_000, dict(hidden=64, lr_actor=0.0005, lr_critic=0.005)),
    "Pendulum": (-250.0, 500_000, dict(hidden=64, lr_actor=0.0005, lr_critic=0.005)),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--task", default="InvertedPendulum", choices=tuple(TASKS))
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--betas", type=float, nargs="+", default=[0.0, -0.01])
    ap.add_argument("--steps", type=int, default=None, help="env steps per agent (default: the task's budget)")
    ap.add_argument("--json", type=Path, default=REPO / "bench" / "out" / "continuous_learning.json")
    args = ap.parse_args()
    torch.set_num_threads(1)
    target, budget, settings = TASKS[args.task]
    budget = args.steps or budget
    spec = ALL_ENV_SPECS[args.task]
    cases = [(beta, seed) for beta in args.betas for seed in range(args.seeds)]
    K = len(cases)
    agents = make_agents("r_ac", spec.observation_size, 0, settings["hidden"], beta=[b for b, _ in cases],
                         gamma=0.99, lr_actor=settings["lr_actor"], lr_critic=settings["lr_critic"],
                         seed=[s for _, s in cases], action_low=spec.action_low, action_high=spec.action_high)
    env = make_env(args.task, K, seed=1000)     # environment k: seed stream 1000 + k
    obs = env.reset()
    returns = [[] for _ in range(K)]
    running = np.zeros(K)
    reached_at = np.full(K, -1)
    start = time.time()
    for step in range(1, budget + 1):
        obs, reward, terminated, truncated = local_loop.step(agents, env, obs)   # the project's one step
        running += reward
        done = terminated | truncated
        for k in np.flatnonzero(done):
            returns[k].append(running[k])
            running[k] = 0.0
            if reached_at[k] < 0 and len(returns[k]) >= WINDOW and np.mean(returns[k][-WINDOW:]) >= target:
                reached_at[k] = step
        if step % 25_000 == 0:
            recent = [np.mean(r[-WINDOW:]) if r else float("nan") for r in returns]
            print(f"step {step:,}/{budget:,} ({time.time() - start:.0f} s): 100-episode averages per beta "
                  + "; ".join(f"{b:g}: median {np.median(recent[i * args.seeds:(i + 1) * args.seeds]):.0f}"
                              for i, b in enumerate(args.betas)), flush=True)
    rows = []
    for i, beta in enumerate(args.betas):
        ks = range(i * args.seeds, (i + 1) * args.seeds)
        best = [float(np.max(np.convolve(returns[k], np.ones(WINDOW) / WINDOW, "valid")))
                if len(returns[k]) >= WINDOW else float("nan") for k in ks]
        hits = [int(reached_at[k]) for k in ks if reached_at[k] > 0]
        rows.append({"beta": beta, "reached": len(hits), "seeds": args.seeds,
                     "median_step_reached": float(np.median(hits)) if hits else None,
                     "best_100_episode_average": best, "episodes": [len(returns[k]) for k in ks]})
    print(f"\n{args.task}, R-AC (Gaussian policy) {settings}, {budget:,} steps per agent, target {target:g} "
          f"(100-episode average), {time.time() - start:.0f} s")
    print("| beta | reached | median step reached | best 100-episode average per seed |")
    print("|---|---|---|---|")
    for r in rows:
        median = f"{r['median_step_reached']:,.0f}" if r["median_step_reached"] else "-"
        print(f"| {r['beta']:g} | {r['reached']} of {r['seeds']} | {median} | "
              + ", ".join(f"{b:.0f}" for b in r["best_100_episode_average"]) + " |")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"task": args.task, "algorithm": "r_ac", "settings": settings, "steps": budget,
                                     "target": target, "rows": rows, "seconds": time.time() - start}, indent=1))
    print(f"JSON: {args.json}")


if __name__ == "__main__":
    main()
