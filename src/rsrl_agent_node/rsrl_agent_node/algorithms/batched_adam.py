"""Adam for K independent agents at once, with per-agent gradient units.

Same update as torch.optim.Adam (betas (0.9, 0.999), eps 1e-8, bias correction), but
  * lr is a tensor [K] (one learning rate per agent),
  * the step count is per agent, and a boolean update mask [K] says whose update is due
    (an R-REINFORCE agent only moves at the end of *its* episode; masked-out agents keep their
    parameters, moments and step count untouched),
  * gradients come in per-agent *units*: the caller passes g_unit and c [K] with
        literal gradient = g_unit * e^{c}.
    The moments are stored in the unit of the last update. When the unit changes from c_old to
    c_new the stored moments are re-expressed in the new unit,
        m <- m * e^{c_old - c_new},   v <- v * e^{2 (c_old - c_new)},
    so m, v are *exactly* the moments of the literal gradient sequence, divided by e^{c_new},
    e^{2 c_new}. Since m_hat / sqrt(v_hat) is invariant to rescaling both, the parameter step equals
    Adam's step on the literal gradients, except that eps is measured in the current unit (i.e.
    literal eps' = eps * e^{c_new}). This is why e^{+-100}-sized weights never have to exist as
    numbers anywhere: same algorithm, other units.
    The exponent of the conversion is clipped to +-300: beyond that float64 cannot hold the
    ratio of the two sides anyway (the smaller one is below 1 ulp of the larger), so the clip
    changes nothing representable, and it prevents inf * 0 = NaN on zero moments.
"""
from __future__ import annotations

from typing import Dict, List, Optional, Sequence

import torch

_CLIP = 300.0


class BatchedAdam:
    def __init__(self, params: Sequence[torch.Tensor], lr: torch.Tensor, betas=(0.9, 0.999), eps: float = 1e-8):
        self.params = list(params)
        K = self.params[0].shape[0]
        self.lr = torch.as_tensor(lr, dtype=torch.float64).reshape(K).clone()
        self.beta1, self.beta2 = float(betas[0]), float(betas[1])
        self.eps = float(eps)
        self.m = [torch.zeros_like(p, dtype=torch.float64) for p in self.params]
        self.v = [torch.zeros_like(p, dtype=torch.float64) for p in self.params]
        self.step_count = torch.zeros(K, dtype=torch.int64)
        self.unit = torch.zeros(K, dtype=torch.float64)  # c of the stored moments

    @staticmethod
    def _bc(x: torch.Tensor, p: torch.Tensor) -> torch.Tensor:
        """Broadcast a per-agent [K] tensor against a parameter [K, ...]."""
        return x.reshape((-1,) + (1,) * (p.dim() - 1))

    @torch.no_grad()
    def step(self, grads: Sequence[torch.Tensor], mask: Optional[torch.Tensor] = None,
             unit: Optional[torch.Tensor] = None) -> None:
        """Descend along `grads` (in units e^{unit}) for the agents in `mask`."""
        K = self.step_count.shape[0]
        mask = torch.ones(K, dtype=torch.bool) if mask is None else mask.to(torch.bool).reshape(K)
        if not bool(mask.any()):
            return
        unit = torch.zeros(K, dtype=torch.float64) if unit is None else unit.to(torch.float64).reshape(K)
        # re-express the stored moments in the new unit (only for agents that update)
        d = torch.where(mask, (self.unit - unit).clamp(-_CLIP, _CLIP), torch.zeros_like(unit))
        f1, f2 = torch.exp(d), torch.exp(2.0 * d)
        self.unit = torch.where(mask, unit, self.unit)
        self.step_count = self.step_count + mask.to(torch.int64)
        step = self.step_count.to(torch.float64).clamp(min=1.0)
        bias_correction1 = 1.0 - self.beta1 ** step
        bias_correction2_sqrt = torch.sqrt(1.0 - self.beta2 ** step)
        step_size = self.lr / bias_correction1
        # identical arithmetic on both paths, so a batch with a partial mask gives bit-for-bit what
        # K = 1 (all-True fast path) gives
        everyone = bool(mask.all())
        for p, g, m, v in zip(self.params, grads, self.m, self.v):
            g = g.to(torch.float64)
            m_new = m * self._bc(f1 * self.beta1, p) + (1.0 - self.beta1) * g
            v_new = v * self._bc(f2 * self.beta2, p) + (1.0 - self.beta2) * (g * g)
            denom = v_new.sqrt() / self._bc(bias_correction2_sqrt, p) + self.eps
            delta = self._bc(step_size, p) * m_new / denom
            if everyone:  # fast path (R-AC: everybody updates every step)
                m.copy_(m_new); v.copy_(v_new); p.sub_(delta)
            else:
                mk = self._bc(mask, p)
                m.copy_(torch.where(mk, m_new, m))
                v.copy_(torch.where(mk, v_new, v))
                p.sub_(torch.where(mk, delta, torch.zeros_like(delta)))

    def state_dict(self) -> Dict[str, object]:
        return {"lr": self.lr.clone(), "m": [t.clone() for t in self.m], "v": [t.clone() for t in self.v],
                "step_count": self.step_count.clone(), "unit": self.unit.clone(),
                "betas": [self.beta1, self.beta2], "eps": self.eps}

    def load_state_dict(self, sd: Dict[str, object]) -> None:
        self.lr = sd["lr"].clone()
        for dst, src in zip(self.m, sd["m"]):
            dst.copy_(src)
        for dst, src in zip(self.v, sd["v"]):
            dst.copy_(src)
        self.step_count = sd["step_count"].clone()
        self.unit = sd["unit"].clone()
        self.beta1, self.beta2 = (float(b) for b in sd["betas"])
        self.eps = float(sd["eps"])
