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

Implementation: the per-element arithmetic (+ - * /, all correctly rounded, so identical in
numpy and torch) runs in numpy on views of the torch storage -- on nets this small the cost is
per-call overhead, which numpy has less of; exp, pow and sqrt stay torch calls (torch's
vectorised sqrt is not always correctly rounded) so every bit is what the torch formulation gives. Only the agents that update are touched (rows), so a step for
3 of 64 agents costs a 3-row step, with the same per-element arithmetic as the all-agents step.
"""
from __future__ import annotations

from typing import Any, Dict, Optional, Sequence

import numpy as np
import torch

_CLIP = 300.0


_BIAS_TABLES: Dict[tuple, tuple] = {}


def _bias_corrections(beta1: float, beta2: float, steps: np.ndarray):
    """(1 - beta1^n, sqrt(1 - beta2^n)) for step counts n, looked up in a table that grows by doubling.

    Entry n is what torch gives for a one-element step tensor: torch.pow(scalar, tensor) is
    libm's pow there (= Python's float **), and torch.sqrt is lane-independent.
    """
    key = (beta1, beta2)
    tables = _BIAS_TABLES.get(key)
    need = int(steps.max()) + 1
    if tables is None or tables[0].shape[0] < need:
        size = max(1024, need, 2 * (0 if tables is None else tables[0].shape[0]))
        n = [float(i) for i in range(size)]
        bc1 = np.array([1.0 - beta1 ** i for i in n])
        bc2 = torch.sqrt(torch.tensor([1.0 - beta2 ** i for i in n], dtype=torch.float64)).numpy()
        tables = _BIAS_TABLES[key] = (bc1, bc2)
    return tables[0][steps], tables[1][steps]


def _np(x) -> np.ndarray:
    return x.detach().numpy() if torch.is_tensor(x) else np.asarray(x)


class BatchedAdam:
    def __init__(self, params: Sequence[torch.Tensor], lr: torch.Tensor, betas=(0.9, 0.999), eps: float = 1e-8):
        self.params = list(params)
        K = self.params[0].shape[0]
        self._lr = np.array(_np(lr), dtype=np.float64).reshape(K)
        self.beta1, self.beta2 = float(betas[0]), float(betas[1])
        self.eps = float(eps)
        self.m = [torch.zeros_like(p, dtype=torch.float64) for p in self.params]
        self.v = [torch.zeros_like(p, dtype=torch.float64) for p in self.params]
        self._step_count = np.zeros(K, dtype=np.int64)
        self._unit = np.zeros(K, dtype=np.float64)  # c of the stored moments
        # numpy views of the same storage (params, m, v are only ever updated in place)
        self._p_np = [p.detach().numpy() for p in self.params]
        self._m_np = [t.numpy() for t in self.m]
        self._v_np = [t.numpy() for t in self.v]

    # per-agent state, read as snapshots (as when they were rebuilt by every step)
    @property
    def lr(self) -> torch.Tensor:
        return torch.from_numpy(self._lr.copy())

    @lr.setter
    def lr(self, value: torch.Tensor) -> None:
        self._lr[...] = _np(value).reshape(self._lr.shape)

    @property
    def step_count(self) -> torch.Tensor:
        return torch.from_numpy(self._step_count.copy())

    @step_count.setter
    def step_count(self, value) -> None:
        self._step_count[...] = _np(value).reshape(self._step_count.shape)

    @property
    def unit(self) -> torch.Tensor:
        return torch.from_numpy(self._unit.copy())

    @unit.setter
    def unit(self, value) -> None:
        self._unit[...] = _np(value).reshape(self._unit.shape)

    @torch.no_grad()
    def step(self, grads: Sequence[torch.Tensor], mask: Optional[torch.Tensor] = None,
             unit: Optional[torch.Tensor] = None) -> None:
        """Descend along `grads` [K, ...] (in units e^{unit} [K]) for the agents in `mask` [K]."""
        K = self._step_count.shape[0]
        rows = None
        if mask is not None:
            chosen = np.asarray(_np(mask), dtype=bool).reshape(K)
            if not chosen.any():
                return
            if not chosen.all():
                rows = np.flatnonzero(chosen)
        units = np.zeros(K) if unit is None else np.asarray(_np(unit), dtype=np.float64).reshape(K)
        sel = slice(None) if rows is None else rows
        self.step_rows([_np(g)[sel] for g in grads], rows, units[sel])

    def step_rows(self, grads: Sequence[np.ndarray], rows: Optional[np.ndarray], unit: np.ndarray) -> None:
        """The update for agents `rows` (int array; None = all) given their gradients [n, ...] and units [n].

        The arithmetic of step(), in place and in the same order (so the same bits).
        """
        sel = slice(None) if rows is None else rows
        # re-express the stored moments in the new unit: factors e^{d}, e^{2d}, d = c_old - c_new
        d = np.empty((2, unit.shape[0]))
        np.subtract(self._unit[sel], unit, out=d[0])
        np.minimum(np.maximum(d[0], -_CLIP, out=d[0]), _CLIP, out=d[0])
        np.multiply(d[0], 2.0, out=d[1])
        f = torch.exp(torch.from_numpy(d)).numpy()
        f1, f2 = f[0] * self.beta1, f[1] * self.beta2
        self._unit[sel] = unit
        self._step_count[sel] += 1
        bias_correction1, bias_correction2_sqrt = _bias_corrections(self.beta1, self.beta2,
                                                                    np.maximum(self._step_count[sel], 1))
        step_size = self._lr[sel] / bias_correction1
        for i, g in enumerate(grads):
            p, m, v = self._p_np[i], self._m_np[i], self._v_np[i]
            if rows is not None:
                p, m, v = p[rows], m[rows], v[rows]            # copies, written back below
            col = (-1,) + (1,) * (p.ndim - 1)
            # m <- m e^{d} beta1 + (1 - beta1) g ;  v <- v e^{2d} beta2 + (1 - beta2) g^2
            tmp = np.multiply(g, 1.0 - self.beta1)
            np.multiply(m, f1.reshape(col), out=m)
            np.add(m, tmp, out=m)
            np.multiply(g, g, out=tmp)
            np.multiply(tmp, 1.0 - self.beta2, out=tmp)
            np.multiply(v, f2.reshape(col), out=v)
            np.add(v, tmp, out=v)
            # p <- p - (lr / bc1) m / (sqrt(v) / sqrt(bc2) + eps)
            denom = torch.from_numpy(v).sqrt().numpy()
            np.divide(denom, bias_correction2_sqrt.reshape(col), out=denom)
            np.add(denom, self.eps, out=denom)
            np.multiply(m, step_size.reshape(col), out=tmp)
            np.divide(tmp, denom, out=tmp)
            np.subtract(p, tmp, out=p)
            if rows is not None:
                self._p_np[i][rows], self._m_np[i][rows], self._v_np[i][rows] = p, m, v

    def state_dict(self) -> Dict[str, Any]:
        return {"lr": self.lr, "m": [t.clone() for t in self.m], "v": [t.clone() for t in self.v],
                "step_count": self.step_count, "unit": self.unit,
                "betas": [self.beta1, self.beta2], "eps": self.eps}

    def load_state_dict(self, sd: Dict[str, Any]) -> None:
        self.lr = sd["lr"]
        for dst, src in zip(self.m, sd["m"]):
            dst.copy_(src)
        for dst, src in zip(self.v, sd["v"]):
            dst.copy_(src)
        self.step_count = sd["step_count"]
        self.unit = sd["unit"]
        self.beta1, self.beta2 = (float(b) for b in sd["betas"])
        self.eps = float(sd["eps"])
