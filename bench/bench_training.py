"""In-process training throughput: rsrl's core versus a plain gymnasium + torch loop.

The reference is the loop anyone would write first (CleanRL-style, one agent): a torch
nn.Sequential policy (and critic), gymnasium's CartPole-v1, and per step forward, Categorical
sample, env.step; R-AC then does critic forward on s and s', the TD error, backward and an Adam
step for actor and critic every step; REINFORCE keeps the log-probs and does backward + Adam at
the end of each episode. Same network sizes (4-16-2), gamma 0.99, 200-step cap.

Measured in the same run, on the same machine, side by side:
  plain loop (K = 1)  vs  rsrl core, K = 1 (make_agents + VectorEnv N = 1)
                      vs  rsrl core, K = 64 agents in one batch (VectorEnv N = 64), per agent-step
Targets (issue 9): K = 1 >= 3x the plain loop; K = 64 per-agent-step >= 30x.

    python bench/bench_training.py [--seconds 6] [--json bench/out/training.json]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch

REPO = Path(__file__).resolve().parents[1]
for pkg in ("rsrl_common", "rsrl_agent_node", "rsrl_env_node"):
    sys.path.insert(0, str(REPO / "src" / pkg))

from rsrl_agent_node.algorithms import make_agents  # noqa: E402
from rsrl_env_node.vector_env import make_vector_env  # noqa: E402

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
    env = make_vector_env("CartPole", num_envs=K, max_episode_steps=CAP, seed=0)
    agents = make_agents(algorithm, 4, 2, HIDDEN, beta=-0.001 if algorithm == "r_ac" else -0.1,
                         gamma=GAMMA, lr_actor=1e-3, lr_critic=1e-3, seed=list(range(K)))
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


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=6.0, help="timed seconds per configuration")
    parser.add_argument("--json", default=str(REPO / "bench" / "out" / "training.json"))
    args = parser.parse_args()
    torch.set_num_threads(1)

    rows, targets = [], []
    for algorithm in ("r_ac", "r_reinforce"):
        plain = plain_loop(algorithm, args.seconds)
        single = rsrl_loop(algorithm, 1, args.seconds)
        batched = rsrl_loop(algorithm, 64, args.seconds)
        rows.append({"algorithm": algorithm, "plain_steps_per_s": plain, "rsrl_k1_steps_per_s": single,
                     "rsrl_k64_agent_steps_per_s": batched})
        targets += [
            {"name": f"in-process {algorithm} K=1 vs plain loop", "ratio": single / plain, "target": 3.0},
            {"name": f"in-process {algorithm} K=64 per agent-step vs plain loop", "ratio": batched / plain,
             "target": 30.0},
        ]
        print(f"{algorithm:12s} plain {plain:9.0f} steps/s | rsrl K=1 {single:9.0f} ({single / plain:5.2f}x) "
              f"| rsrl K=64 {batched:9.0f} agent-steps/s ({batched / plain:6.1f}x)", flush=True)
    for t in targets:
        t["met"] = t["ratio"] >= t["target"]
    out = {"benchmark": "training", "seconds_per_config": args.seconds, "results": rows, "targets": targets}
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(out, indent=2))
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
