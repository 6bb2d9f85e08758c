"""The in-process training/evaluation loop: K agents, each with its own environment of a VectorEnv.

It makes the calls the agent node makes over topics, in the same order, per agent:
    act(s_0), observe(r_1, s_1, ...), act(s_1), ..., observe(r_T, s_T, terminated, truncated),
    [reset] act(s'_0), ...
(the node answers a final entry without calling act(); so does this loop, which resets instead).
The environment is driven like the env node drives it: one reset() of all environments at the
start (make the VectorEnv with the env node's seed and seed_every_episode=True), then step(), and reset(mask=done) for the
environments whose episode just ended. So with the same seeds a run over ROS topics (K = 1) and
this loop end with the same network parameters (tests/test_agent_node.py checks it).

Batching: all K agents step together (the core's act/observe take every agent at once), so an
agent that has finished its `num_episodes` keeps playing -- and, in training, learning -- until
every agent has; only its first `num_episodes` episodes are returned. Callers that need each
agent's state after exactly `num_episodes` episodes should run with K = 1.
"""
from __future__ import annotations

from typing import Callable, List, Optional

import numpy as np

from .episode_stats import EpisodeAccumulator, EpisodeRecord


def step(agents, env, obs):
    """One step of the loop, for every agent at once: a_t = act(s_t), the env steps, observe(r_t, s_{t+1}),
    and the environments whose episode ended are reset.

    This is the one training/evaluation step of the project: run_episodes below and the sweep
    engine (rsrl_research.engine.train_group) both call it, and the agent node makes the same core
    calls over topics. Returns (obs for the next act(), reward, terminated, truncated).
    """
    actions = agents.act(obs).numpy()
    if agents.continuous:   # the env gets them as Action.action_values carries them: float32
        actions = actions.astype(np.float32)
    next_obs, reward, terminated, truncated = env.step(actions)
    reward = np.asarray(reward, dtype=np.float64)
    agents.observe(reward, next_obs, terminated, truncated)
    done = np.asarray(terminated, dtype=bool) | np.asarray(truncated, dtype=bool)
    if done.any():
        next_obs = env.reset(mask=done)
    return next_obs, reward, terminated, truncated


def _pole_lengths(env) -> np.ndarray:
    """Each environment's pole length in force (NaN for kinds without one, as EnvStep says)."""
    lengths = getattr(env, "pole_length", None)
    return np.full(env.num_envs, np.nan) if lengths is None else lengths


def run_episodes(agents, env, num_episodes: int, *, gamma: Optional[float] = None,
                 on_episode: Optional[Callable[[int, EpisodeRecord], None]] = None,
                 max_steps: Optional[int] = None) -> List[List[EpisodeRecord]]:
    """Play until every agent has finished `num_episodes` episodes; returns records[k] (K lists).

    agents: BatchedAgents with K == env.num_envs (train or frozen, as set by the caller).
    env: a freshly made VectorEnv (this function resets it first, as the env node does).
    gamma: discount of the reported discounted return (default: the agents' gamma).
    on_episode(k, record): called at every finished episode of agent k (also after its quota).
    max_steps: optional safety cap on the number of vector steps.
    """
    K = int(agents.K)
    if env.num_envs != K:
        raise ValueError(f"{K} agents need {K} environments, the VectorEnv has {env.num_envs}")
    gamma = float(agents.gamma if gamma is None else gamma)
    records: List[List[EpisodeRecord]] = [[] for _ in range(K)]
    episode_ids = np.zeros(K, dtype=np.int64)
    frozen_count = agents.episodes_completed.clone()   # eval episodes are not training episodes
    accumulators = [EpisodeAccumulator(gamma) for _ in range(K)]

    obs = env.reset()
    for k, length in enumerate(_pole_lengths(env)):
        accumulators[k].start(length)
    steps = 0
    while min(len(r) for r in records) < num_episodes:
        if max_steps is not None and steps >= max_steps:
            raise RuntimeError(f"max_steps {max_steps} reached before {num_episodes} episodes per agent")
        obs, reward, terminated, truncated = step(agents, env, obs)
        steps += 1
        done = np.asarray(terminated, dtype=bool) | np.asarray(truncated, dtype=bool)
        counts = agents.episodes_completed if agents.train else frozen_count
        for k in range(K):
            accumulators[k].add(reward[k])
            if done[k]:
                record = accumulators[k].finish(k, int(episode_ids[k]), bool(terminated[k]), int(counts[k]))
                if len(records[k]) < num_episodes:
                    records[k].append(record)
                if on_episode is not None:
                    on_episode(k, record)
        if done.any():
            episode_ids[done] += 1
            lengths = _pole_lengths(env)
            for ended in np.flatnonzero(done):
                accumulators[ended].start(lengths[ended])
    return records
