"""Evaluation speed: 1000 episodes x 7 pole lengths of a trained CartPole policy (200-step cap).

Side by side, same run (2 shared cores: compare the ratio, not the figures):
  1. vectorised: rsrl_research.engine.evaluation_returns -- the `rsrl sweep` test engine: one
     VectorEnv of 1000 CartPoles per pole length, the frozen actor batched over all of them,
     actions sampled with the core's counter-based sampler; seconds and env-steps/s for all 7000;
  2. gymnasium one env at a time: gymnasium CartPole-v1 (pole length set on env.unwrapped, the
     'consistent' convention), the same frozen actor acting on one observation per step (the
     core's act() with K = 1); env-steps/s over a subset of the episodes (all 7000 would take
     minutes), and the seconds the full 7000 would take at that rate.
Target: vectorised env-steps/s >= 10 x the one-at-a-time loop.
The policy: --checkpoint FILE (a rsrl agents checkpoint, agent 0 is used) or, by default,
R-REINFORCE (beta -0.1, lr 0.01, seed 0) trained in-process for --train-episodes episodes.
Usage: source env.sh; python bench/bench_eval.py [--json bench/out/eval.json]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

REPO = Path(__file__).resolve().parents[1]
for pkg in ("rsrl_agent_node", "rsrl_env_node", "rsrl_research"):
    sys.path.insert(0, str(REPO / "src" / pkg))

LENGTHS = [0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8]


def trained_agents(checkpoint, episodes: int):
    from rsrl_agent_node.algorithms import load, make_agents
    from rsrl_agent_node.local_loop import run_episodes
    from rsrl_env_node.vector_env import make_vector_env
    if checkpoint:
        return load(checkpoint), f"checkpoint {checkpoint}"
    agents = make_agents("r_reinforce", 4, 2, 16, beta=-0.1, lr_actor=0.01, seed=0)
    records = run_episodes(agents, make_vector_env("CartPole", 1, 200, seed=0), episodes)[0]
    mean = float(np.mean([r.episode_return for r in records[-20:]]))
    return agents, f"R-REINFORCE trained in-process for {episodes} episodes (last-20 mean return {mean:.0f})"


def vectorised(agents, episodes: int) -> dict:
    from rsrl_research.engine import evaluation_returns
    spec = SimpleNamespace(env="CartPole", test_episodes=episodes, test_lengths=LENGTHS, max_episode_steps=200,
                           length_convention="consistent", test_policy="sample")
    seeds = [int(agents.seed[0])]
    counter = {}
    t0 = time.perf_counter()
    means = [float(evaluation_returns(agents, spec, seeds, i, counter=counter)[0].mean()) for i in range(len(LENGTHS))]
    seconds = time.perf_counter() - t0
    return {"episodes": episodes * len(LENGTHS), "env_steps": counter["agent_steps"], "seconds": seconds,
            "env_steps_per_s": counter["agent_steps"] / seconds, "mean_return_by_length": dict(zip(map(str, LENGTHS), means))}


def one_at_a_time(agents, episodes_per_length: int) -> dict:
    import gymnasium as gym

    from rsrl_agent_node.algorithms import agents_from_state
    state = agents.state_dict()
    state["hyper"] = dict(state["hyper"], num_agents=1, **{k: state["hyper"][k][:1] for k in ("beta", "lr_actor", "lr_critic", "seed")})
    frozen = agents_from_state(state) if agents.K == 1 else None
    if frozen is None:
        raise SystemExit("use a checkpoint of a single agent for the one-at-a-time reference")
    frozen.train = False
    env = gym.make("CartPole-v1", max_episode_steps=200)
    steps, returns = 0, []
    t0 = time.perf_counter()
    for i, length in enumerate(LENGTHS):
        env.unwrapped.length = length
        env.unwrapped.polemass_length = env.unwrapped.masspole * length
        for e in range(episodes_per_length):
            obs, _ = env.reset(seed=1000 * i + e)
            total, done = 0.0, False
            while not done:
                action = int(frozen.act(obs[None])[0])
                obs, reward, terminated, truncated, _ = env.step(action)
                total += reward
                steps += 1
                done = terminated or truncated
            returns.append(total)
    seconds = time.perf_counter() - t0
    return {"episodes": episodes_per_length * len(LENGTHS), "env_steps": steps, "seconds": seconds,
            "env_steps_per_s": steps / seconds, "mean_return": float(np.mean(returns))}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--episodes", type=int, default=1000, help="episodes per pole length (vectorised)")
    parser.add_argument("--reference-episodes", type=int, default=20, help="episodes per pole length, one at a time")
    parser.add_argument("--checkpoint", default="")
    parser.add_argument("--train-episodes", type=int, default=400)
    parser.add_argument("--json", default=str(REPO / "bench" / "out" / "eval.json"))
    args = parser.parse_args()
    import torch
    torch.set_num_threads(1)
    agents, origin = trained_agents(args.checkpoint, args.train_episodes)
    agents.train = False
    print(f"policy: {origin}")
    vec = vectorised(agents, args.episodes)
    ref = one_at_a_time(agents, args.reference_episodes)
    ref["seconds_for_all_episodes"] = vec["env_steps"] / ref["env_steps_per_s"]
    ratio = vec["env_steps_per_s"] / ref["env_steps_per_s"]
    print(f"vectorised (engine.evaluation_returns): {vec['episodes']} episodes, {vec['env_steps']} env-steps in "
          f"{vec['seconds']:.1f} s = {vec['env_steps_per_s']:.0f} env-steps/s; mean return by length "
          + ", ".join(f"{k}: {v:.0f}" for k, v in vec["mean_return_by_length"].items()))
    print(f"gymnasium one env at a time: {ref['env_steps_per_s']:.0f} env-steps/s ({ref['episodes']} episodes); "
          f"the same {vec['episodes']} episodes would take ~{ref['seconds_for_all_episodes']:.0f} s; ratio {ratio:.1f}x")
    result = {"machine_note": "2 shared cores; figures vary with load, ratios are the point", "policy": origin,
              "vectorised": vec, "one_at_a_time": ref,
              "targets": [{"name": "eval: 7000 episodes vectorised vs gymnasium one at a time", "ratio": ratio,
                           "target": 10.0, "met": bool(ratio >= 10.0)}]}
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
