"""R-REINFORCE with an entropy bonus: the example of docs/adding_an_algorithm.md.

Alg. 1's loss plus -entropy_coef * sum_t gamma^t H(pi(.|s_t)), the usual exploration bonus
(Williams & Peng 1991; CleanRL's ent_coef). entropy_coef = 0 (the default) is R-REINFORCE itself,
step for step. This file is all it takes: @register makes "r_reinforce_entropy" a name of
make_agents, of the agent node's `algorithm` parameter and of `rsrl sweep` (with a group for it
in the preset or --config; "parameters": {"entropy_coef": ...} sets the bonus).
"""
from __future__ import annotations

import math

import torch

from .agents import EpisodeBatch, RReinforce
from .registry import register
from .weights import gamma_powers


@register("r_reinforce_entropy")
class RReinforceEntropy(RReinforce):
    # the algorithm's own make_agents parameters and their defaults
    extra_parameters = {**RReinforce.extra_parameters, "entropy_coef": 0.0}

    def __init__(self, *args, entropy_coef: float = 0.0, **kwargs):
        if not (math.isfinite(entropy_coef) and entropy_coef >= 0):
            raise ValueError(f"entropy_coef must be finite and >= 0, got {entropy_coef}")
        self.entropy_coef = float(entropy_coef)
        super().__init__(*args, **kwargs)

    def actor_loss(self, ep: EpisodeBatch) -> torch.Tensor:
        """Alg. 1's loss minus entropy_coef * sum_t gamma^t H(pi(.|s_t)), per agent [n]."""
        discount = gamma_powers(self.gamma, ep.entropy.shape[1])                  # gamma^t
        bonus = torch.where(ep.valid, discount * ep.entropy, torch.zeros_like(ep.entropy)).sum(dim=1)   # H(pi(.|s_t))
        return super().actor_loss(ep) - self.entropy_coef * bonus
