"""Defaults that learn: every algorithm with the agent node's default hyperparameters, 10 seeds,
CartPole with the 200-step cap, 2000 training episodes, through the in-process loop
(rsrl_agent_node.local_loop: the same core calls the node makes over topics).

Per case it prints how many seeds reach a 100-episode average return >= 195 ("reached"), the
median episode at which they first do, and how many of those later fall below a 100-episode
average of 150 ("collapsed"), plus the mean of the last 100 episodes per seed.
Targets (R-AC beta = -0.001 and the risk-neutral OAC): reached >= 8 of 10, collapsed 0.

    python bench/bench_defaults.py [--episodes 2000] [--seeds 10] [--json bench/out/defaults.json]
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

from rsrl_agent_node.algorithms import make_agents  # noqa: E402
from rsrl_agent_node.algorithms.defaults import DEFAULTS  # noqa: E402
from rsrl_agent_node.local_loop import run_episodes  # noqa: E402
from rsrl_env_node.vector_env import make_vector_env  # noqa: E402

CAP, TARGET, FLOOR, WINDOW = 200, 195.0, 150.0, 100
# (algorithm, beta, is a target case): beta 0 is the node's default; -0.1 is the demo's R-REINFORCE
CASES = [("r_reinforce", 0.0, False), ("r_reinforce", -0.1, False), ("reinforce_baseline", 0.0, False),
         ("r_ac", -0.001, True), ("r_ac", 0.0, True)]


def moving_average(x: np.ndarray, w: int) -> np.ndarray:
    c = np.cumsum(np.insert(x, 0, 0.0))
    return (c[w:] - c[:-w]) / w


def score(returns: np.ndarray) -> dict:
    """returns [seeds, episodes] -> reached / median episode / collapsed / last-100 means."""
    reached, first, collapsed = 0, [], 0
    for r in returns:
        ma = moving_average(r, WINDOW)
        hit = np.flatnonzero(ma >= TARGET)
        if hit.size:
            reached += 1
            first.append(int(hit[0]) + WINDOW)
            collapsed += bool((ma[hit[0]:] < FLOOR).any())
    return {"seeds": int(returns.shape[0]), "reached": reached,
            "median_episode": float(np.median(first)) if first else None, "collapsed": collapsed,
            "last100": [round(float(x), 1) for x in returns[:, -100:].mean(axis=1)]}


def run_case(algorithm: str, beta: float, seeds: int, episodes: int) -> dict:
    hp = DEFAULTS[algorithm]
    critic = {"lr_critic": hp["lr_critic"], "critic_hidden": int(hp["critic_hidden"]) or None} \
        if algorithm != "r_reinforce" else {}
    agents = make_agents(algorithm, 4, 2, 16, beta=beta, gamma=0.99, lr_actor=hp["lr_actor"],
                         seed=list(range(seeds)), **critic)
    env = make_vector_env("CartPole", seeds, CAP, seed=0)     # env k: the node's stream for seed k
    t0 = time.monotonic()
    records = run_episodes(agents, env, episodes)
    returns = np.array([[rec.episode_return for rec in recs] for recs in records])
    return {"algorithm": algorithm, "beta": beta, **hp, "seconds": round(time.monotonic() - t0, 1),
            **score(returns)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=2000)
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--only", nargs="*", help="algorithms to run (default: all cases)")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    torch.set_num_threads(1)
    results, targets = [], []
    print(f"CartPole, cap {CAP}, {args.episodes} episodes, {args.seeds} seeds, node defaults; "
          f"reached = 100-episode average >= {TARGET:g}; collapsed = later below {FLOOR:g}")
    for algorithm, beta, is_target in CASES:
        if args.only and algorithm not in args.only:
            continue
        r = run_case(algorithm, beta, args.seeds, args.episodes)
        results.append(r)
        med = "-" if r["median_episode"] is None else f"{r['median_episode']:.0f}"
        critic = f", critic {int(r['critic_hidden']) or 16} units" if algorithm != "r_reinforce" else ""
        print(f"{algorithm:18s} beta {beta:<7g} lr {r['lr_actor']:g}/{r['lr_critic']:g}{critic}: reached "
              f"{r['reached']}/{r['seeds']}, median episode {med}, collapsed {r['collapsed']}, "
              f"last-100 means {r['last100']} ({r['seconds']:.0f} s)", flush=True)
        if is_target:
            targets.append({"name": f"{algorithm} beta {beta:g}: seeds reaching {TARGET:g}, none collapsing",
                            "reached": r["reached"], "collapsed": r["collapsed"],
                            "met": r["reached"] >= 0.8 * r["seeds"] and r["collapsed"] == 0})
    for t in targets:
        print(f"target {t['name']}: {t['reached']} reached, {t['collapsed']} collapsed -> "
              f"{'met' if t['met'] else 'NOT met'}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"cases": results, "learning_targets": targets}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
