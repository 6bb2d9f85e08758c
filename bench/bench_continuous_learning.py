"""Learning on continuous control (issue 31 item 4's targets): a Gaussian policy (R-AC by default),
10 seeds, beta = 0 and a risk-averse beta, one step budget per agent, through the in-process loop
(the core calls the agent node makes over topics; all agents batched, each on its own environment).

Per setting it prints how many seeds reach the target 100-episode average return within the budget
("reached"), the median env step at which they first do, each seed's best 100-episode average and
the median final one (the last 100 episodes: does learning hold?). Targets: InvertedPendulum >= 950
(of 1,000) within 300,000 steps on 8 of 10 seeds for beta = 0 and one beta < 0; Pendulum >= -250
within 500,000 steps on 8 of 10. docs/continuous_learning.md has the measurements.

A grid is one process: every flag that takes several values multiplies the settings. lr_actor,
lr_critic and beta vary per agent inside one batch; hidden, critic_hidden, gamma, lr_decay_episodes
and log_std_init are per batch (one make_agents call, with its own environments, per combination).

    python bench/bench_continuous_learning.py [--task InvertedPendulum] [--seeds 10]
        [--betas 0 -0.01] [--steps 300000] [--lr-actor 0.0005] [--lr-critic 0.005] [--hidden 64]
        [--critic-hidden 64] [--gamma 0.99] [--lr-decay-episodes 0] [--log-std-init 0]
        [--algorithm r_ac] [--json bench/out/continuous_learning_<task>.json]
Without setting flags the task's best settings found (TASKS below) are used.
"""
from __future__ import annotations

import argparse
import itertools
import json
import os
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
SHARED = ("hidden", "critic_hidden", "gamma", "lr_decay_episodes", "log_std_init")   # one value per batch
PER_AGENT = ("lr_actor", "lr_critic", "beta")                                       # vary inside a batch
# task -> (target 100-episode average, step budget, the best settings found for it: the defaults here)
TASKS = {
    # gamma 0.995: beta = 0 9 of 10 seeds, beta = -0.003 10 of 10 (docs/continuous_learning.md)
    "InvertedPendulum": (950.0, 300_000, dict(algorithm="r_ac", hidden=64, critic_hidden=64, gamma=[0.995],
                                              lr_decay_episodes=1000.0, log_std_init=0.0, lr_actor=0.0005,
                                              lr_critic=0.01, betas=[0.0, -0.003])),
    # no setting tried reaches the target (docs/continuous_learning.md): the one run at full budget
    "Pendulum": (-250.0, 500_000, dict(algorithm="r_ac", hidden=64, critic_hidden=64, gamma=[0.9],
                                       lr_decay_episodes=0.0, log_std_init=0.0, lr_actor=0.0005,
                                       lr_critic=0.01, betas=[0.0, -0.01])),
}


def _set_log_std(agents, value: float) -> None:
    """Every agent's initial log sigma (distributions.LOG_STD_INIT is 0): written into the actor's
    flat parameters in place, before any step (Adam's moments are still zero)."""
    agents.actor.unflatten(agents.actor.flat)[4].fill_(float(value))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--task", default="InvertedPendulum", choices=tuple(TASKS))
    ap.add_argument("--algorithm", default=None, help="r_ac (default), r_reinforce or reinforce_baseline")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--betas", type=float, nargs="+", default=None)
    ap.add_argument("--steps", type=int, default=None, help="env steps per agent (default: the task's budget)")
    ap.add_argument("--lr-actor", type=float, nargs="+", default=None)
    ap.add_argument("--lr-critic", type=float, nargs="+", default=None)
    ap.add_argument("--hidden", type=int, nargs="+", default=None)
    ap.add_argument("--critic-hidden", type=int, nargs="+", default=None)
    ap.add_argument("--gamma", type=float, nargs="+", default=None)
    ap.add_argument("--lr-decay-episodes", type=float, nargs="+", default=None,
                    help="tau of alpha_n = alpha / (1 + n / tau), n training episodes (0: constant)")
    ap.add_argument("--log-std-init", type=float, nargs="+", default=None, help="initial log sigma")
    ap.add_argument("--no-gamma-t", action="store_true",
                    help="R-AC without Alg. 2's gamma^t factor on the updates (an ablation, not Alg. 2)")
    ap.add_argument("--every", type=int, default=25_000, help="progress line every this many steps")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "1")))
    target, budget, best = TASKS[args.task]
    budget = args.steps or budget
    algorithm = args.algorithm or best["algorithm"]
    has_critic = algorithm != "r_reinforce"

    def values(name):
        given = getattr(args, name if name != "beta" else "betas")
        if given is not None:
            return given
        value = best["betas" if name == "beta" else name]
        return value if isinstance(value, list) else [value]

    spec = ALL_ENV_SPECS[args.task]
    batches = []   # one make_agents call per combination of the shared settings
    for shared in itertools.product(*(values(n) for n in SHARED)):
        sh = dict(zip(SHARED, shared))
        if not has_critic:
            sh.pop("critic_hidden")
        per = [dict(zip(PER_AGENT, p)) for p in itertools.product(*(values(n) for n in PER_AGENT))]
        if not has_critic:
            per = [{k: v for k, v in p.items() if k != "lr_critic"} for p in per]
            per = [dict(t) for t in dict.fromkeys(tuple(p.items()) for p in per)]
        cases = [(p, seed) for p in per for seed in range(args.seeds)]
        kw = dict(beta=[p["beta"] for p, _ in cases], lr_actor=[p["lr_actor"] for p, _ in cases],
                  seed=[s for _, s in cases])
        if has_critic:
            kw.update(lr_critic=[p["lr_critic"] for p, _ in cases], critic_hidden=sh["critic_hidden"])
        agents = make_agents(algorithm, spec.observation_size, 0, sh["hidden"], gamma=sh["gamma"],
                             lr_decay_episodes=sh["lr_decay_episodes"], action_low=spec.action_low,
                             action_high=spec.action_high, **kw)
        _set_log_std(agents, sh["log_std_init"])
        if args.no_gamma_t:
            agents.discount_updates = False
        env = make_env(args.task, len(cases), seed=1000)     # environment k: seed stream 1000 + k
        K = len(cases)
        batches.append(dict(shared=sh, per=per, agents=agents, env=env, obs=env.reset(), K=K,
                            returns=[[] for _ in range(K)], running=np.zeros(K), reached_at=np.full(K, -1)))
    start = time.time()
    print(f"{args.task}, {algorithm}, {sum(b['K'] for b in batches)} agents in {len(batches)} batch(es), "
          f"{budget:,} steps each", flush=True)
    for step in range(1, budget + 1):
        for b in batches:
            b["obs"], reward, terminated, truncated = local_loop.step(b["agents"], b["env"], b["obs"])
            b["running"] += reward
            for k in np.flatnonzero(terminated | truncated):
                rets = b["returns"][k]
                rets.append(b["running"][k])
                b["running"][k] = 0.0
                if b["reached_at"][k] < 0 and len(rets) >= WINDOW and np.mean(rets[-WINDOW:]) >= target:
                    b["reached_at"][k] = step
        if step % args.every == 0:
            parts = []
            for b in batches:
                recent = [np.mean(r[-WINDOW:]) if r else float("nan") for r in b["returns"]]
                for i, _ in enumerate(b["per"]):
                    sl = slice(i * args.seeds, (i + 1) * args.seeds)
                    parts.append(f"{np.median(recent[sl]):.0f}/{(b['reached_at'][sl] > 0).sum()}")
            print(f"step {step:,} ({time.time() - start:.0f} s) median avg/reached: " + " ".join(parts), flush=True)
    rows = []
    for b in batches:
        for i, p in enumerate(b["per"]):
            ks = range(i * args.seeds, (i + 1) * args.seeds)
            rets = [b["returns"][k] for k in ks]
            best_avg = [float(np.max(np.convolve(r, np.ones(WINDOW) / WINDOW, "valid"))) if len(r) >= WINDOW
                        else float("nan") for r in rets]
            final = [float(np.mean(r[-WINDOW:])) if r else float("nan") for r in rets]
            hits = [int(b["reached_at"][k]) for k in ks if b["reached_at"][k] > 0]
            rows.append({**b["shared"], **p, "algorithm": algorithm, "reached": len(hits), "seeds": args.seeds,
                         "median_step_reached": float(np.median(hits)) if hits else None,
                         "reached_at": [int(b["reached_at"][k]) for k in ks],
                         "best_100_episode_average": best_avg, "final_100_episode_average": final,
                         "final_at_target": int(sum(f >= target for f in final)),
                         "episodes": [len(r) for r in rets]})
    print(f"\n{args.task}, {algorithm} (Gaussian policy), {budget:,} steps per agent, target {target:g} "
          f"(100-episode average), {time.time() - start:.0f} s")
    keys = [k for k in SHARED + PER_AGENT if len({str(r.get(k)) for r in rows}) > 1] or ["beta"]
    fixed = {k: rows[0].get(k) for k in SHARED + PER_AGENT if k not in keys and k in rows[0]}
    fixed["gamma_t_on_updates"] = not args.no_gamma_t
    print("settings common to all rows:", fixed)
    print("| " + " | ".join(keys) + " | reached | median step reached | final >= target | median final "
          "| best 100-episode average per seed |")
    print("|" + "---|" * (len(keys) + 5))
    for r in rows:
        median = f"{r['median_step_reached']:,.0f}" if r["median_step_reached"] else "-"
        print("| " + " | ".join(f"{r[k]:g}" for k in keys) + f" | {r['reached']} of {r['seeds']} | {median} | "
              f"{r['final_at_target']} | {np.nanmedian(r['final_100_episode_average']):.0f} | "
              + ", ".join(f"{x:.0f}" for x in r["best_100_episode_average"]) + " |")
    out = args.json or REPO / "bench" / "out" / f"continuous_learning_{args.task}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"task": args.task, "algorithm": algorithm, "steps": budget, "target": target,
                               "rows": rows, "gamma_t_on_updates": not args.no_gamma_t,
                               "seconds": time.time() - start}, indent=1))
    print(f"JSON: {out}")


if __name__ == "__main__":
    main()
