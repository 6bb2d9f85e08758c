"""Adam for K independent agents at once: torch.optim.Adam's update, with one row per agent.

The parameters are [K, P] tensors (row k = agent k, see policy.BatchedMLP). Compared with
torch.optim.Adam (betas (0.9, 0.999), eps 1e-8, bias correction, no weight decay) two things are
per agent:
  * the learning rate, a tensor lr [K] (each agent its own alpha; 0 freezes an agent);
  * the step count, and an update mask [K]: an R-REINFORCE agent only moves at the end of *its*
    episode, so the agents outside the mask keep their parameters, moments and step count.
For one agent and mask all-true the arithmetic is torch.optim.Adam's (torch/optim/adam.py,
`_single_tensor_adam`) up to rounding, which tests/test_algorithms.py checks.
"""
from __future__ import annotations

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
        # per-agent scalars live in numpy: a few [K] operations per step, cheaper there than as
        # tensor ops (each torch call costs microseconds on vectors this short)
        self._lr = np.zeros(K)
        self._steps = np.zeros(K, dtype=np.int64)
        self.lr = lr

    @property
    def lr(self) -> torch.Tensor:
        """float64 [K]: each agent's learning rate (a copy; assign to change)."""
        return torch.tensor(self._lr)

    @lr.setter
    def lr(self, value) -> None:
        self._lr = np.array(value.tolist() if torch.is_tensor(value) else value, dtype=np.float64).reshape(-1) \
            * np.ones(self._steps.shape[0])

    @property
    def lr_array(self) -> np.ndarray:
        """The learning rates as the optimiser holds them (read-only; assigning lr replaces it)."""
        return self._lr

    @property
    def step_count(self) -> torch.Tensor:
        """int64 [K]: Adam steps made per agent (a copy)."""
        return torch.tensor(self._steps)

    @step_count.setter
    def step_count(self, value) -> None:
        self._steps = np.array(value.tolist() if torch.is_tensor(value) else value, dtype=np.int64).reshape(-1)

    @torch.no_grad()
    def step(self, grads: Sequence[torch.Tensor], mask: Optional[torch.Tensor] = None) -> None:
        """One Adam step along the loss gradients `grads` ([K, ...] each) for the agents in mask [K]
        (None: every agent). An agent outside the mask keeps m, v, its parameters and step count:
        its coefficients are beta = 1, 1 - beta = 0 and step size 0, so they multiply by 1 and add 0."""
        if mask is None:
            chosen = np.ones(self._steps.shape[0], dtype=bool)
        else:
            chosen = np.array(mask.tolist() if torch.is_tensor(mask) else mask, dtype=bool).reshape(-1)
            if not chosen.any():
                return
        self._steps += chosen
        n = np.maximum(self._steps, 1).astype(np.float64)
        bias_correction1 = 1 - self.beta1 ** n
        bias_correction2_sqrt = np.sqrt(1 - self.beta2 ** n)
        coefficients = torch.from_numpy(np.stack([
            np.where(chosen, self.beta1, 1.0), np.where(chosen, 1 - self.beta1, 0.0),     # m: beta1, 1 - beta1
            np.where(chosen, self.beta2, 1.0), np.where(chosen, 1 - self.beta2, 0.0),     # v: beta2, 1 - beta2
            bias_correction2_sqrt, np.where(chosen, -self._lr / bias_correction1, 0.0),   # -lr / (1 - beta1^n)
        ])[:, :, None])
        b1, c1, b2, c2, bc2_sqrt, neg_step_size = coefficients
        for p, m, v, g in zip(self.params, self.m, self.v, grads):
            m.mul_(b1).addcmul_(g, c1)                                # m <- beta1 m + (1 - beta1) g
            v.mul_(b2).addcmul_(g * c2, g)                            # v <- beta2 v + (1 - beta2) g^2
            denom = v.sqrt().div_(bc2_sqrt).add_(self.eps)            # sqrt(v / (1 - beta2^n)) + eps
            p.addcdiv_(m * neg_step_size, denom)                      # p <- p - lr m / (1 - beta1^n) / denom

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
