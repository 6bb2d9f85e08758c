"""Adam for K independent agents at once: torch.optim.Adam's update, with one row per agent.

The parameters are [K, P] tensors (row k = agent k, see policy.BatchedMLP). Compared with
torch.optim.Adam (betas (0.9, 0.999), eps 1e-8, bias correction, no weight decay) two things are
per agent:
  * the learning rate, a tensor lr [K] (each agent its own alpha; 0 freezes an agent);
  * the step count, and an update mask [K]: an R-REINFORCE agent only moves at the end of *its*
    episode, so the agents outside the mask keep their parameters, moments and step count.
For one agent and mask all-true the arithmetic is torch.optim.Adam's single-tensor path
(torch/optim/adam.py, `_single_tensor_adam`), which tests/test_algorithms.py checks.
"""
from __future__ import annotations

from typing import Any, Dict, Optional, Sequence

import torch


class BatchedAdam:
    def __init__(self, params: Sequence[torch.Tensor], lr: torch.Tensor, betas=(0.9, 0.999), eps: float = 1e-8):
        self.params = list(params)
        K = self.params[0].shape[0]
        self.lr = torch.as_tensor(lr, dtype=torch.float64).reshape(K).clone()
        self.beta1, self.beta2 = float(betas[0]), float(betas[1])
        self.eps = float(eps)
        self.m = [torch.zeros_like(p, dtype=torch.float64) for p in self.params]   # first moments
        self.v = [torch.zeros_like(p, dtype=torch.float64) for p in self.params]   # second moments
        self.step_count = torch.zeros(K, dtype=torch.int64)

    @torch.no_grad()
    def step(self, grads: Sequence[torch.Tensor], mask: Optional[torch.Tensor] = None) -> None:
        """One Adam step along the loss gradients `grads` ([K, ...] each) for the agents in mask [K]
        (None: every agent)."""
        if mask is None:
            self.step_count += 1
        else:
            if not bool(mask.any()):
                return
            self.step_count += mask
        n = self.step_count.clamp(min=1).to(torch.float64)
        bias_correction1 = 1 - self.beta1 ** n
        bias_correction2_sqrt = (1 - self.beta2 ** n).sqrt()
        step_size = self.lr / bias_correction1                                 # [K]
        for p, m, v, g in zip(self.params, self.m, self.v, grads):
            col = (-1,) + (1,) * (p.dim() - 1)                                 # [K] -> [K, 1, ...]
            new_m = m.lerp(g, 1 - self.beta1)                                  # beta1 m + (1 - beta1) g
            new_v = (v * self.beta2).addcmul_(g, g, value=1 - self.beta2)      # beta2 v + (1 - beta2) g^2
            denom = (new_v.sqrt() / bias_correction2_sqrt.reshape(col)).add_(self.eps)
            new_p = p - step_size.reshape(col) * new_m / denom
            if mask is None:
                m.copy_(new_m)
                v.copy_(new_v)
                p.copy_(new_p)
            else:
                keep = mask.reshape(col)
                m.copy_(torch.where(keep, new_m, m))
                v.copy_(torch.where(keep, new_v, v))
                p.copy_(torch.where(keep, new_p, p))

    def state_dict(self) -> Dict[str, Any]:
        return {"lr": self.lr.clone(), "m": [t.clone() for t in self.m], "v": [t.clone() for t in self.v],
                "step_count": self.step_count.clone(), "betas": [self.beta1, self.beta2], "eps": self.eps}

    def load_state_dict(self, sd: Dict[str, Any]) -> None:
        # checkpoints of the previous core stored the moments in units e^{unit} (m * e^{unit} is the
        # literal first moment, v * e^{2 unit} the second): convert them to the literal moments
        unit = torch.as_tensor(sd.get("unit", torch.zeros_like(self.lr)), dtype=torch.float64)
        self.lr.copy_(torch.as_tensor(sd["lr"], dtype=torch.float64).reshape(self.lr.shape))
        for dst, src in zip(self.m, sd["m"]):
            dst.copy_(src * torch.exp(unit).reshape((-1,) + (1,) * (src.dim() - 1)))
        for dst, src in zip(self.v, sd["v"]):
            dst.copy_(src * torch.exp(2 * unit).reshape((-1,) + (1,) * (src.dim() - 1)))
        self.step_count.copy_(torch.as_tensor(sd["step_count"]).reshape(self.step_count.shape))
        self.beta1, self.beta2 = (float(b) for b in sd["betas"])
        self.eps = float(sd["eps"])
