"""The policy's action distribution: categorical (discrete kinds) or diagonal Gaussian (continuous).

The actor network's output parametrises pi(.|s; theta):
- `Categorical(A)`: the output is A logits, pi = softmax; an action is an int64.
- `DiagonalGaussian(low, high)`: the output is the mean mu_theta(s) [d] (linear, unbounded) and the
  actor holds a learnt, state-independent log standard deviation log_std [d] (initially
  LOG_STD_INIT); pi(a|s) = N(mu_theta(s), diag(exp(2 log_std))), an action is float64 [d].

Continuous actions are sampled unclipped, a = mu + sigma z, and clipped to [low, high] only for the
environment (`for_env`); the agent learns from the log-probability of the unclipped sample a, which
is what it drew (CleanRL's and Stable-Baselines3's choice; the env applies the clipped one). The
alternative -- a squashed (tanh) Gaussian -- changes the policy class; this keeps the paper's
score-function gradients exactly as for the discrete case, with log pi the Gaussian's.

Sampling draws from the agent's counter-based uniforms (rng.py): one uniform per action dimension,
z = Phi^{-1}(u) with u moved off 0 by half a grid step (u is a multiple of 2^-53 in [0, 1)), so
a K = 1 agent and agent k of a batch draw the same actions for the same seed.
"""
from __future__ import annotations

from typing import Optional, Sequence, Tuple

import numpy as np
import torch

LOG_STD_INIT = 0.0          # sigma = 1 at the start (CleanRL, SB3)
_HALF_GRID = 2.0 ** -54     # half the spacing of the uniforms (multiples of 2^-53)


class Categorical:
    """pi(.|s) = softmax(logits): an action is one of num_actions integers."""

    continuous = False
    log_std_init: Optional[float] = None

    def __init__(self, num_actions: int):
        if int(num_actions) < 1:
            raise ValueError(f"a discrete policy needs num_actions >= 1, got {num_actions}")
        self.num_actions = self.out_size = int(num_actions)
        self.action_shape: Tuple[int, ...] = ()
        self.action_dtype = np.int64

    # sampling: rng.choose_actions on the softmax (agents.act, protocol.FrozenPolicy)

    def for_env(self, actions: np.ndarray) -> np.ndarray:
        return actions

    def log_prob_entropy(self, logits: torch.Tensor, actions: torch.Tensor, log_std=None):
        """log pi(a|s) and H(pi(.|s)) for logits [..., A] and int64 actions [...]."""
        log_probs = torch.log_softmax(logits, dim=-1)
        log_pi = log_probs.gather(-1, actions.unsqueeze(-1)).squeeze(-1)
        return log_pi, -(log_probs.exp() * log_probs).sum(dim=-1)


class DiagonalGaussian:
    """pi(a|s) = N(mu_theta(s), diag(sigma^2)), sigma = exp(log_std) learnt and state-independent."""

    continuous = True
    log_std_init: Optional[float] = LOG_STD_INIT

    def __init__(self, low: Sequence[float], high: Sequence[float]):
        self.low = np.asarray(low, dtype=np.float64).reshape(-1)
        self.high = np.asarray(high, dtype=np.float64).reshape(-1)
        if self.low.shape != self.high.shape or self.low.size == 0 or not (self.low < self.high).all():
            raise ValueError(f"action bounds must be two equal-length vectors with low < high, got {low} and {high}")
        self.num_actions = 0
        self.out_size = int(self.low.size)
        self.action_shape = (self.out_size,)
        self.action_dtype = np.float64

    def sample(self, mean: np.ndarray, log_std: np.ndarray, u: np.ndarray, greedy: bool) -> np.ndarray:
        """mean [n, d], log_std [n, d], uniforms u [n, d] -> the unclipped sample [n, d] (greedy: the mean)."""
        if greedy:
            return mean.copy()
        z = torch.special.ndtri(torch.from_numpy(u + _HALF_GRID)).numpy()
        return mean + np.exp(log_std) * z

    def for_env(self, actions: np.ndarray) -> np.ndarray:
        """The action the environment applies: the sample clipped to [low, high]."""
        return np.clip(actions, self.low, self.high)

    def log_prob_entropy(self, mean: torch.Tensor, actions: torch.Tensor, log_std: torch.Tensor):
        """log pi(a|s) = sum_j log N(a_j; mu_j, sigma_j^2) and H = sum_j (1/2 + log sqrt(2 pi) + log sigma_j)."""
        dist = torch.distributions.Normal(mean, log_std.exp())
        return dist.log_prob(actions).sum(dim=-1), dist.entropy().sum(dim=-1)


def action_distribution(num_actions: int, action_low=None, action_high=None):
    """Categorical(num_actions), or DiagonalGaussian(action_low, action_high) when bounds are given."""
    if action_low is None and action_high is None:
        return Categorical(num_actions)
    if action_low is None or action_high is None:
        raise ValueError("a continuous policy needs both action_low and action_high")
    if int(num_actions) not in (0, len(np.atleast_1d(action_low))):
        raise ValueError(f"num_actions is {num_actions} for a continuous policy with "
                         f"{len(np.atleast_1d(action_low))} action dimensions: pass 0")
    return DiagonalGaussian(action_low, action_high)

