"""Counter-based per-agent random numbers, so that sampling does not depend on K.

Agent k's i-th uniform is a pure function of (seed_k, i): u = splitmix64(splitmix64(seed_k) ^ i)
mapped to [0, 1) with 53 bits. A batch of K agents therefore draws, for agent k, exactly the
numbers a K = 1 agent with the same seed would draw -- no shared stream whose consumption order
depends on the batch. The only state is one int64 counter per agent, trivially checkpointed.
"""
from __future__ import annotations

import numpy as np

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)


def splitmix64(x: np.ndarray) -> np.ndarray:
    """Vectorised splitmix64 finaliser (Steele, Lea & Flood 2014) on uint64 arrays (wraps mod 2^64)."""
    with np.errstate(over="ignore"):
        z = x + _GOLDEN
        z = (z ^ (z >> np.uint64(30))) * _M1
        z = (z ^ (z >> np.uint64(27))) * _M2
        return z ^ (z >> np.uint64(31))


def mixed_seeds(seeds) -> np.ndarray:
    """splitmix64(seed_k) as uint64 [K] (seeds: int64 array or tensor): the half of each draw that never changes."""
    seeds = seeds.numpy() if hasattr(seeds, "numpy") else np.asarray(seeds)
    return splitmix64(seeds.astype(np.int64).view(np.uint64))


def uniform_block(mixed: np.ndarray, counters: np.ndarray, block: int) -> np.ndarray:
    """float64 [K, block]: column j is draw number counters + j of agent k's stream.

    Drawing `block` numbers per agent at once costs about what one draw did, and since draw i of
    agent k is a pure function of (seed_k, i), pre-drawing changes nothing about the stream.
    """
    c = (counters.astype(np.int64)[:, None] + np.arange(block, dtype=np.int64)).view(np.uint64)
    z = splitmix64(mixed[:, None] ^ c)
    return (z >> np.uint64(11)).astype(np.float64) * (1.0 / 9007199254740992.0)


def choose_actions(probs: np.ndarray, u: np.ndarray, greedy: bool = False) -> np.ndarray:
    """The one action-selection rule of the project: probs [n, A], uniforms u [n] -> int64 [n].

    Sampling is the inverse CDF, a = #{j < A - 1 : cdf_j <= u} (so a cdf that rounds to slightly
    below 1 cannot give an out-of-range action); greedy takes the most probable action (the
    uniform is drawn anyway by the caller, so the stream position does not depend on the mode).
    Used by the agents' act() (node, local loop, sweep training) and the sweep's batched tests.
    """
    if greedy:
        return probs.argmax(axis=-1).astype(np.int64)
    return (np.cumsum(probs, axis=-1)[:, :-1] <= u[:, None]).sum(axis=-1).astype(np.int64)
