"""In-process training throughput: rsrl's core versus a plain gymnasium + torch loop.

The reference is the loop anyone would write first (CleanRL-style, one agent): a torch
nn.Sequential policy (and critic), gymnasium's CartPole-v1, and per step forward, Categorical
sample, env.step; R-AC then does critic forward on s and s', the TD error, backward and an Adam
step for actor and critic every step; REINFORCE keeps the log-probs and does backward + Adam at
the end of each episode. Same network sizes (4-16-2), gamma 0.99, 200-step cap.

Measured in the same run, on the same machine, side by side (each in a fresh process, the
configurations alternating --repeats times; medians, and the median of the paired ratios):
  plain loop (K = 1)  vs  rsrl core, K = 1 (make_agents + VectorEnv N = 1)
                      vs  rsrl core, K = 64 agents in one batch (VectorEnv N = 64), per agent-step
and both rsrl figures also for a previous revision of the core (--previous, default b710308, the
hand-derived one; see bench/previous.py).
Targets: K = 1 >= 3x the plain loop; K = 64 per-agent-step >= 30x the plain loop (issue 9), and
>= 0.8x the previous core (issue 28).

    python bench/bench_training.py [--seconds 4] [--repeats 3] [--previous REV | --previous none]
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from previous import DEFAULT_PREVIOUS, REPO, add_to_path, measure_in_subprocess, source_tree  # noqa: E402

GAMMA, HIDDEN, CAP = 0.99, 16, 200


def plain_loop(algorithm: str, seconds: float) -> float:
    """Agent-steps/s of the obvious single-agent loop."""
    import gymnasium as gym
    from torch import nn
    from torch.distributions import Categorical

    torch.manual_seed(0)
    env = gym.make("CartPole-v1", max_episode_steps=CAP)
    actor = nn.Sequential(nn.Linear(4, HIDDEN), nn.ReLU(), nn.Linear(HIDDEN, 2))
    critic = nn.Sequential(nn.Linear(4, HIDDEN), nn.ReLU(), nn.Linear(HIDDEN, 1))
    opt_a = torch.optim.Adam(actor.parameters(), lr=1e-3)
    opt_c = torch.optim.Adam(critic.parameters(), lr=1e-3)
    obs, _ = env.reset(seed=0)
    steps, log_probs, rewards, t = 0, [], [], 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        s = torch.as_tensor(obs)
        dist = Categorical(logits=actor(s))
        a = dist.sample()
        obs, r, terminated, truncated, _ = env.step(int(a))
        steps += 1
        if algorithm == "r_ac":
            s1 = torch.as_tensor(obs)
            with torch.no_grad():
                v1 = torch.zeros(()) if terminated else critic(s1).squeeze()
            v = critic(s).squeeze()
            delta = r + GAMMA * v1 - v
            actor_loss = -(GAMMA ** t) * delta.detach() * dist.log_prob(a)
            critic_loss = (GAMMA ** t) * delta.pow(2)
            opt_a.zero_grad(); actor_loss.backward(); opt_a.step()
            opt_c.zero_grad(); critic_loss.backward(); opt_c.step()
        else:
            log_probs.append(dist.log_prob(a))
            rewards.append(r)
        t += 1
        if terminated or truncated:
            if algorithm != "r_ac":
                R, returns = 0.0, []
                for r_ in reversed(rewards):
                    R = r_ + GAMMA * R
                    returns.insert(0, R)
                weights = torch.tensor(returns) * GAMMA ** torch.arange(len(returns))
                loss = -(weights * torch.stack(log_probs)).sum()
                opt_a.zero_grad(); loss.backward(); opt_a.step()
                log_probs, rewards = [], []
            obs, _ = env.reset()
            t = 0
    return steps / (time.perf_counter() - start)


def rsrl_loop(algorithm: str, K: int, seconds: float) -> float:
    """Agent-steps/s of the rsrl core: K agents, each with its own environment of a VectorEnv."""
    from rsrl_agent_node.algorithms import make_agents
    from rsrl_env_node.vector_env import make_vector_env

    env = make_vector_env("CartPole", num_envs=K, max_episode_steps=CAP, seed=0)
    critic = {"lr_critic": 1e-3} if algorithm == "r_ac" else {}
    agents = make_agents(algorithm, 4, 2, HIDDEN, beta=-0.001 if algorithm == "r_ac" else -0.1,
                         gamma=GAMMA, lr_actor=1e-3, seed=list(range(K)), **critic)
    obs = env.reset()
    steps = 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        actions = agents.act(obs).numpy()
        obs, reward, terminated, truncated = env.step(actions)
        agents.observe(reward, obs, terminated, truncated)
        done = terminated | truncated
        if done.any():
            obs = env.reset(mask=done)
        steps += K
    return steps / (time.perf_counter() - start)


def worker(args) -> None:
    add_to_path(Path(args.src))
    torch.set_num_threads(1)
    steps_per_s = plain_loop(args.algorithm, args.seconds) if args.K == 0 else rsrl_loop(args.algorithm, args.K, args.seconds)
    print(json.dumps({"steps_per_s": steps_per_s}))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=4.0, help="timed seconds per measurement")
    parser.add_argument("--repeats", type=int, default=3, help="alternating rounds of every configuration")
    parser.add_argument("--previous", default=DEFAULT_PREVIOUS, help="git revision to compare with ('none': skip)")
    parser.add_argument("--json", default=str(REPO / "bench" / "out" / "training.json"))
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--src", help=argparse.SUPPRESS)
    parser.add_argument("--algorithm", help=argparse.SUPPRESS)
    parser.add_argument("--K", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        worker(args)
        return 0
    script = Path(__file__).resolve()
    current = source_tree(None)
    previous = source_tree(args.previous) if args.previous != "none" else None
    # (label, src tree, K): K = 0 is the plain loop (it imports nothing of rsrl)
    configs = [("plain", current, 0), ("k1", current, 1), ("k64", current, 64)]
    if previous is not None:
        configs += [("previous_k1", previous, 1), ("previous_k64", previous, 64)]
    rows, targets = [], []
    for algorithm in ("r_ac", "r_reinforce"):
        runs: dict = {label: [] for label, _, _ in configs}
        for _ in range(args.repeats):
            for label, src, K in configs:
                runs[label].append(measure_in_subprocess(script, src, [
                    "--algorithm", algorithm, "--K", str(K), "--seconds", str(args.seconds)])["steps_per_s"])

        def ratio(a: str, b: str, runs: dict = runs) -> float:
            return statistics.median(x / y for x, y in zip(runs[a], runs[b]))

        row = {"algorithm": algorithm, **{label: statistics.median(v) for label, v in runs.items()},
               "runs": runs}
        rows.append(row)
        targets += [
            {"name": f"in-process {algorithm} K=1 vs plain loop", "ratio": ratio("k1", "plain"), "target": 3.0},
            {"name": f"in-process {algorithm} K=64 per agent-step vs plain loop", "ratio": ratio("k64", "plain"),
             "target": 30.0},
        ]
        line = (f"{algorithm:12s} plain {row['plain']:8.0f} steps/s | rsrl K=1 {row['k1']:8.0f} "
                f"({ratio('k1', 'plain'):4.2f}x plain) | K=64 {row['k64']:8.0f} agent-steps/s "
                f"({ratio('k64', 'plain'):5.1f}x plain)")
        if previous is not None:
            targets.append({"name": f"in-process {algorithm} K=64 vs previous core ({args.previous})",
                            "ratio": ratio("k64", "previous_k64"), "target": 0.8})
            line += (f"\n{'':12s} previous ({args.previous}): K=1 {row['previous_k1']:8.0f} "
                     f"(current/previous {ratio('k1', 'previous_k1'):4.2f}x) | K=64 {row['previous_k64']:8.0f} "
                     f"(current/previous {ratio('k64', 'previous_k64'):4.2f}x)")
        print(line, flush=True)
    for t in targets:
        t["met"] = t["ratio"] >= t["target"]
        print(f"  {'met ' if t['met'] else 'MISS'} {t['name']}: {t['ratio']:.2f}x (target {t['target']}x)")
    out = {"benchmark": "training", "seconds_per_config": args.seconds, "repeats": args.repeats,
           "previous": args.previous, "results": rows, "targets": targets}
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(out, indent=2))
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
