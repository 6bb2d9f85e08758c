"""Adam for K independent agents at once: torch.optim.Adam's update, with one row per agent.

The parameters are [K, P] tensors (row k = agent k, see policy.BatchedMLP); the agents hold
actor and critic in one such tensor, so one step moves both networks in a handful of tensor ops
(on nets this small a step costs per-op overhead, not arithmetic). Compared with
torch.optim.Adam (betas (0.9, 0.999), eps 1e-8, bias correction, no weight decay) two things are
per agent:
  * the learning rate, lr [K] (each agent its own alpha; 0 freezes an agent), or [K, P] (a rate
    per agent and parameter: the actor's columns alpha, the critic's alpha_bar);
  * the step count, and an update mask [K]: an R-REINFORCE agent only moves at the end of *its*
    episode, so the agents outside the mask keep their parameters, moments and step count.
For one agent and mask all-true the arithmetic is torch.optim.Adam's (torch/optim/adam.py,
`_single_tensor_adam`) up to rounding, which tests/test_algorithms.py checks. One rearrangement:
torch divides sqrt(v) by sqrt(1 - beta2^n) before adding eps; here numerator and denominator are
both multiplied by sqrt(1 - beta2^n) (step size lr sqrt(1 - beta2^n) / (1 - beta1^n), eps scaled
alike), the same update with one tensor op fewer.
"""
from __future__ import annotations

import math
from typing import Any, Dict, Optional, Sequence

import numpy as np
import torch


class BatchedAdam:
    def __init__(self, params: Sequence[torch.Tensor], lr, betas=(0.9, 0.999), eps: float = 1e-8):
        self.params = list(params)
        K = self.params[0].shape[0]
        self.beta1, self.beta2 = float(betas[0]), float(betas[1])
        self.eps = float(eps)
        self.m = [torch.zeros_like(p, dtype=torch.float64) for p in self.params]   # first moments
        self.v = [torch.zeros_like(p, dtype=torch.float64) for p in self.params]   # second moments
        # scratch for each step's denominator and numerator (no allocation per step)
        self._denom = [torch.empty_like(p, dtype=torch.float64) for p in self.params]
        self._numer = [torch.empty_like(p, dtype=torch.float64) for p in self.params]
        # per-agent scalars live in numpy: a few [K] operations per step, cheaper there than as
        # tensor ops (each torch call costs microseconds on vectors this short)
        self._steps = np.zeros(K, dtype=np.int64)
        self._common_steps: Optional[int] = 0     # the step count when every agent has the same one
        self.lr = lr

    @property
    def lr(self) -> torch.Tensor:
        """float64 [K] or [K, P]: the learning rates (a copy; assign to change)."""
        return self._lr_t.clone() if self._lr_t.shape[1] > 1 else self._lr_t[:, 0].clone()

    @lr.setter
    def lr(self, value) -> None:
        lr = torch.as_tensor(value, dtype=torch.float64)
        K = self._steps.shape[0]
        # [K, 1] (one rate per agent) or [K, P]: broadcasts against the [K, P] parameters
        self._lr_t = (lr.reshape(-1, 1) if lr.dim() <= 1 else lr).expand(K, -1).clone()
        self._lr = self._lr_t[:, 0].numpy().copy()

    @property
    def lr_array(self) -> np.ndarray:
        """Each agent's learning rate of the first parameter column, numpy [K] (read-only;
        assigning lr replaces it)."""
        return self._lr

    @property
    def step_count(self) -> torch.Tensor:
        """int64 [K]: Adam steps made per agent (a copy)."""
        return torch.tensor(self._steps)

    @step_count.setter
    def step_count(self, value) -> None:
        self._steps = np.array(value.tolist() if torch.is_tensor(value) else value, dtype=np.int64).reshape(-1)
        self._common_steps = int(self._steps[0]) if (self._steps == self._steps[0]).all() else None

    @torch.no_grad()
    def step(self, grads: Sequence[torch.Tensor], mask: Optional[torch.Tensor] = None) -> None:
        """One Adam step along the loss gradients `grads` ([K, ...] each) for the agents in mask [K]
        (None: every agent). An agent outside the mask keeps m, v, its parameters and step count:
        its coefficients are 1 - beta = 0, beta = 1 and step size 0, so they add 0 and multiply by 1."""
        if mask is None and self._common_steps is not None:
            # every agent steps and all are at the same step (R-AC; a batch whose episodes all end
            # together): scalar coefficients, in Python floats
            self._steps += 1
            self._common_steps = n = self._common_steps + 1
            bias_correction1 = 1 - self.beta1 ** n
            bias_correction2_sqrt = math.sqrt(1 - self.beta2 ** n)
            c1, b2, c2 = 1 - self.beta1, self.beta2, 1 - self.beta2
            eps, neg_step_size = self.eps * bias_correction2_sqrt, -bias_correction2_sqrt / bias_correction1
        else:
            chosen = np.ones(self._steps.shape[0], dtype=bool) if mask is None else \
                np.array(mask.tolist() if torch.is_tensor(mask) else mask, dtype=bool).reshape(-1)
            if not chosen.any():
                return
            self._steps += chosen
            self._common_steps = int(self._steps[0]) if (self._steps == self._steps[0]).all() else None
            steps = np.maximum(self._steps, 1).astype(np.float64)
            bias_corrections1 = 1 - self.beta1 ** steps
            bias_corrections2_sqrt = np.sqrt(1 - self.beta2 ** steps)
            coefficients = torch.from_numpy(np.stack([
                np.where(chosen, 1 - self.beta1, 0.0),                                 # m: 1 - beta1
                np.where(chosen, self.beta2, 1.0), np.where(chosen, 1 - self.beta2, 0.0),   # v: beta2, 1 - beta2
                self.eps * bias_corrections2_sqrt,
                np.where(chosen, -bias_corrections2_sqrt / bias_corrections1, 0.0),     # times lr, below
            ])[:, :, None])
            c1, b2, c2, eps, neg_step_size = coefficients
        for p, m, v, g, denom, numer in zip(self.params, self.m, self.v, grads, self._denom, self._numer):
            m.lerp_(g, c1)                                            # m <- beta1 m + (1 - beta1) g
            if isinstance(c2, float):
                v.mul_(b2).addcmul_(g, g, value=c2)                   # v <- beta2 v + (1 - beta2) g^2
            else:
                v.mul_(b2).addcmul_(g * c2, g)
            torch.sqrt(v, out=denom).add_(eps)                        # sqrt(v) + eps sqrt(1 - beta2^n)
            # p <- p - lr sqrt(1 - beta2^n) / (1 - beta1^n) m / denom
            if isinstance(neg_step_size, float):
                p.addcdiv_(torch.mul(m, self._lr_t, out=numer), denom, value=neg_step_size)
            else:
                p.addcdiv_(torch.mul(m, self._lr_t * neg_step_size, out=numer), denom)

    def state_dict(self) -> Dict[str, Any]:
        return {"lr": self.lr, "m": [t.clone() for t in self.m], "v": [t.clone() for t in self.v],
                "step_count": self.step_count, "betas": [self.beta1, self.beta2], "eps": self.eps}

    def load_state_dict(self, sd: Dict[str, Any]) -> None:
        # checkpoints of the previous core stored the moments in units e^{unit} (m * e^{unit} is the
        # literal first moment, v * e^{2 unit} the second): convert them to the literal moments
        unit = torch.as_tensor(sd.get("unit", torch.zeros(self._steps.shape[0])), dtype=torch.float64)
        self.lr = sd["lr"]
        for dst, src in zip(self.m, sd["m"]):
            dst.copy_(src * torch.exp(unit).reshape((-1,) + (1,) * (src.dim() - 1)))
        for dst, src in zip(self.v, sd["v"]):
            dst.copy_(src * torch.exp(2 * unit).reshape((-1,) + (1,) * (src.dim() - 1)))
        self.step_count = sd["step_count"]
        self.beta1, self.beta2 = (float(b) for b in sd["betas"])
        self.eps = float(sd["eps"])
