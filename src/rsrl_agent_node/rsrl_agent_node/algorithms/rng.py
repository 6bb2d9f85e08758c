"""Counter-based per-agent random numbers, so that sampling does not depend on K.

Agent k's i-th uniform is a pure function of (seed_k, i): u = splitmix64(splitmix64(seed_k) ^ i)
mapped to [0, 1) with 53 bits. A batch of K agents therefore draws, for agent k, exactly the
numbers a K = 1 agent with the same seed would draw -- no shared stream whose consumption order
depends on the batch. The only state is one int64 counter per agent, trivially checkpointed.
"""
from __future__ import annotations

import numpy as np
import torch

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


def uniforms(seeds: torch.Tensor, counters: torch.Tensor) -> torch.Tensor:
    """float64 uniforms in [0, 1), one per agent, for draw number counters[k] of agent seeds[k]."""
    s = seeds.numpy().astype(np.int64).view(np.uint64)
    c = counters.numpy().astype(np.int64).view(np.uint64)
    z = splitmix64(splitmix64(s) ^ c)
    return torch.from_numpy((z >> np.uint64(11)).astype(np.float64) * (1.0 / 9007199254740992.0))


def sample_categorical(probs: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """Inverse-CDF sample per row of probs [K, A] with uniforms u [K] -> int64 [K].

    a = #{j : cdf_j <= u}, clamped to A - 1 so a cdf that rounds to slightly below 1 cannot
    produce an out-of-range action.
    """
    cdf = torch.cumsum(probs, dim=-1)
    a = (cdf <= u.unsqueeze(-1)).sum(dim=-1)
    return a.clamp_(max=probs.shape[-1] - 1).to(torch.int64)


# ---------------------------------------------------------------------- hot-path helpers (numpy)
def mixed_seeds(seeds: torch.Tensor) -> np.ndarray:
    """splitmix64(seed_k) as uint64 [K]: the per-agent half of uniforms() that never changes."""
    return splitmix64(seeds.numpy().astype(np.int64).view(np.uint64))


def uniform_block(mixed: np.ndarray, counters: np.ndarray, block: int) -> np.ndarray:
    """float64 [K, block]: column j is uniforms(seeds, counters + j), bit for bit.

    Drawing `block` numbers per agent at once costs about what one draw did, and since draw i of
    agent k is a pure function of (seed_k, i), pre-drawing changes nothing about the stream.
    """
    c = (counters.astype(np.int64)[:, None] + np.arange(block, dtype=np.int64)).view(np.uint64)
    z = splitmix64(mixed[:, None] ^ c)
    return (z >> np.uint64(11)).astype(np.float64) * (1.0 / 9007199254740992.0)


def sample_categorical_np(probs: np.ndarray, u: np.ndarray) -> np.ndarray:
    """sample_categorical() on numpy arrays: the same cdf (the same sequential sum), the same result.

    The clamp is folded in: the cdf is non-decreasing, so #{j : cdf_j <= u} clamped to A - 1
    equals #{j < A - 1 : cdf_j <= u}.
    """
    return (np.cumsum(probs, axis=-1)[:, :-1] <= u[:, None]).sum(axis=-1)
