r"""One-episode REINFORCE losses of issue 34's two variants, as a specification (not wired in yet).

Self-contained (torch only): the batched core and `reference.py` do not use this file. It states
what `--variant authors` (item 1) and `--weight-form exact` (item 4) compute, so that the core can
implement them and be tested against it, like `reference.py` for Alg. 1 and Alg. 2.

Each function takes one finished episode -- log pi(a_t | s_t) with its graph (`log_probs` [T]) and
the rewards r_t ([T]) -- and returns a loss whose `backward()` gives minus the update direction.

Notation: R_t = sum_{t' >= t} gamma^{t'-t} r_{t'} (reward-to-go), R_0 the whole discounted return.

* `alg1_loss`: Alg. 1 as printed, -sum_t gamma^t (1/beta) e^{beta R_t} log pi(a_t). Its expected
  update is NOT the gradient of its objective J = (1/beta) E[e^{beta R_0}]: step t's weight lacks the
  factor e^{beta * (discounted rewards before t)}, which Alg. 1 treats as a constant (see
  tests/test_claims_alg1_gradient.py: 0.2661 against the exact 0.2162 in a two-step example).
* `exact_loss`: the score-function gradient of J: every step weighted by the whole episode's
  (1/beta) e^{beta R_0}, or, form "causal", by (1/beta) (e^{beta R_0} - e^{beta P_t}) with P_t the
  discounted rewards before t (subtracting a function of the past keeps it unbiased and removes
  the part of the weight that cannot be credited to a_t). Both have the expectation dJ/dtheta.
* `authors_loss`: the REINFORCE update of the authors' released code (rsrl.py, risk_objective
  'BETA', without baseline): weight beta e^{beta R_t} (beta, not 1/beta), the loss AVERAGED over
  the episode's steps, no gamma^t factor. beta = 0 gives R_t, also averaged.
* `authors_baseline_losses`: their REINFORCE with a baseline (beta = 0): advantage
  R_t + gamma V(s_T) - V(s_t) with V(s_T) the critic's value of the state after the last step
  (also at a terminal state), the actor loss averaged over steps without gamma^t, and the critic
  trained on the mean squared advantage.

beta = 0 is plain REINFORCE (weight R_t) in every form. Large |beta R| overflows e^{beta R}: these
are specifications on small numbers; the core computes them in the log domain.
"""
from __future__ import annotations

import torch


def reward_to_go(rewards: torch.Tensor, gamma: float) -> torch.Tensor:
    """R_t = r_t + gamma R_{t+1}, R_T = 0."""
    out = torch.zeros_like(rewards)
    running = torch.zeros((), dtype=rewards.dtype)
    for t in reversed(range(rewards.shape[0])):
        running = rewards[t] + gamma * running
        out[t] = running
    return out


def _discounts(n: int, gamma: float, dtype: torch.dtype) -> torch.Tensor:
    return gamma ** torch.arange(n, dtype=dtype)


def alg1_loss(log_probs: torch.Tensor, rewards: torch.Tensor, beta: float, gamma: float) -> torch.Tensor:
    """Alg. 1: -sum_t gamma^t (1/beta) e^{beta R_t} log pi(a_t)."""
    R = reward_to_go(rewards, gamma)
    weight = R if beta == 0.0 else torch.exp(beta * R) / beta
    return -(_discounts(len(R), gamma, R.dtype) * weight.detach() * log_probs).sum()


def exact_loss(log_probs: torch.Tensor, rewards: torch.Tensor, beta: float, gamma: float,
               form: str = "whole") -> torch.Tensor:
    """The score-function gradient of (1/beta) E[e^{beta R_0}] ("whole" or "causal" weights, above)."""
    if form not in ("whole", "causal"):
        raise ValueError(f"form must be 'whole' or 'causal', got {form!r}")
    R = reward_to_go(rewards, gamma)
    discounts = _discounts(len(R), gamma, R.dtype)
    if beta == 0.0:       # the gradient of E[R_0]: REINFORCE's causal form sum_t gamma^t R_t
        return -(discounts * R.detach() * log_probs).sum()
    R0 = R[0]
    if form == "whole":
        weight = torch.exp(beta * R0).expand_as(R) / beta
    else:
        past = torch.cumsum(discounts * rewards, 0) - discounts * rewards       # P_t = sum_{t' < t} gamma^t' r_t'
        weight = (torch.exp(beta * R0) - torch.exp(beta * past)) / beta
    return -(weight.detach() * log_probs).sum()


def authors_loss(log_probs: torch.Tensor, rewards: torch.Tensor, beta: float, gamma: float) -> torch.Tensor:
    """The authors' released REINFORCE (objective 'BETA'): -mean_t w_t log pi, w_t = beta e^{beta R_t}."""
    R = reward_to_go(rewards, gamma)
    weight = R if beta == 0.0 else beta * torch.exp(beta * R)
    return -(weight.detach() * log_probs).mean()


def authors_baseline_losses(log_probs: torch.Tensor, rewards: torch.Tensor, values: torch.Tensor,
                            value_after_last: torch.Tensor, gamma: float) -> tuple[torch.Tensor, torch.Tensor]:
    """(actor loss, critic loss) of the authors' REINFORCE with a baseline, risk-neutral."""
    R = reward_to_go(rewards, gamma)
    advantage = R + gamma * value_after_last.detach() - values
    return -(advantage.detach() * log_probs).mean(), advantage.pow(2).mean()
