"""Batched one-hidden-layer MLPs: K independent networks held in [K, ...] tensors.

Agent k's layer weights are W[k] with shape [in, out]; a forward pass is a torch.bmm over the
leading agent dimension, so K agents cost one kernel call rather than K. Everything is float64:
the nets are tiny (4-16-2), so it costs nothing, and it leaves headroom for the e^{+-100} factors
that the exponential criterion produces (see weights.py).

Initialisation: agent k is initialised exactly as a K = 1 agent with seed_k -- each agent draws
from its own torch.Generator seeded with seed_k, using the nn.Linear default init
(kaiming_uniform(a=sqrt(5)) for weights == U(-1/sqrt(fan_in), 1/sqrt(fan_in)), same bound for bias).
"""
from __future__ import annotations

import math
from typing import List, Optional, Sequence

import numpy as np
import torch

DTYPE = torch.float64


def _linear_init(fan_in: int, fan_out: int, gen: torch.Generator):
    """nn.Linear.reset_parameters drawn from `gen`; returns W as [in, out] and b as [out]."""
    w = torch.empty(fan_out, fan_in, dtype=DTYPE)
    torch.nn.init.kaiming_uniform_(w, a=math.sqrt(5), generator=gen)
    bound = 1.0 / math.sqrt(fan_in) if fan_in > 0 else 0.0
    b = torch.empty(fan_out, dtype=DTYPE).uniform_(-bound, bound, generator=gen)
    return w.t().contiguous(), b


class BatchedMLP:
    """K MLPs in -> h (ReLU) -> out. Parameters: W1 [K,in,h], b1 [K,h], W2 [K,h,out], b2 [K,out] (views of flat)."""

    def __init__(self, in_size: int, hidden: int, out_size: int, generators: Sequence[torch.Generator]):
        self.in_size, self.hidden, self.out_size = int(in_size), int(hidden), int(out_size)
        w1, b1, w2, b2 = [], [], [], []
        for g in generators:  # one agent at a time, in layer order: identical to a K = 1 build
            a, b = _linear_init(in_size, hidden, g)
            c, d = _linear_init(hidden, out_size, g)
            w1.append(a)
            b1.append(b)
            w2.append(c)
            b2.append(d)
        # All of agent k's parameters live in one row of a flat [K, P] leaf tensor; W1, b1, W2, b2
        # are views into it. Adam then runs on one tensor instead of four (per-step R-AC updates
        # are dominated by per-op overhead on nets this small).
        layers = [torch.stack(t) for t in (w1, b1, w2, b2)]
        self.shapes = [tuple(t.shape[1:]) for t in layers]
        self.flat = torch.cat([t.reshape(t.shape[0], -1) for t in layers], dim=1).requires_grad_(True)
        self.num_params = self.flat.shape[1]
        # The agents' hot path runs without autograd (closed-form gradients below) on views of the
        # same storage: `flat` is only ever updated in place, so these stay valid for its lifetime.
        self._detached = self.flat.detach()
        self._views = self._layer_views(self._detached)
        self._w2_t = self._views[2].transpose(1, 2)

    def unflatten(self, flat: torch.Tensor) -> List[torch.Tensor]:
        """Views [W1, b1, W2, b2] ([n, in, h], [n, h], [n, h, out], [n, out]) of a [n, P] tensor."""
        out, i = [], 0
        for shp in self.shapes:
            n = 1
            for d in shp:
                n *= d
            out.append(flat[:, i:i + n].reshape((flat.shape[0],) + shp))
            i += n
        return out

    @property
    def params(self) -> List[torch.Tensor]:
        return self.unflatten(self.flat)

    @property
    def K(self) -> int:
        return self.flat.shape[0]

    def forward(self, x: torch.Tensor, idx: Optional[torch.Tensor] = None) -> torch.Tensor:
        """x [K, D] -> [K, out], or x [K, T, D] -> [K, T, out] (a whole padded episode per agent).

        With idx (int64 [n]) only agents idx are evaluated (x then has n rows); gradients still
        flow into the full [K, ...] parameters (zero for the other agents).
        """
        w1, b1, w2, b2 = self.unflatten(self.flat if idx is None else self.flat[idx])
        squeeze = x.dim() == 2
        if squeeze:
            x = x.unsqueeze(1)
        h = torch.relu(torch.bmm(x, w1) + b1.unsqueeze(1))
        y = torch.bmm(h, w2) + b2.unsqueeze(1)
        return y.squeeze(1) if squeeze else y

    __call__ = forward

    # ------------------------------------------------------------------ closed-form hot path
    def _layer_views(self, flat: torch.Tensor):
        w1, b1, w2, b2 = self.unflatten(flat)
        return w1, b1.unsqueeze(1), w2, b2.unsqueeze(1)

    def detached_params(self, idx: Optional[torch.Tensor] = None):
        """(W1, b1[:, None], W2, b2[:, None]) without autograd, for all agents or rows idx (a copy)."""
        return self._views if idx is None else self._layer_views(self._detached[idx])

    @staticmethod
    def forward_detached(x: torch.Tensor, params):
        """x [n, T, D] -> (h [n, T, hidden] after the ReLU, y [n, T, out]); the same kernels as forward()."""
        w1, b1, w2, b2 = params
        h = torch.relu(torch.bmm(x, w1) + b1)
        return h, torch.bmm(h, w2) + b2

    def numpy_copy(self, k: int = 0) -> NumpyMLP:
        """A frozen numpy copy of agent k's network (acting without torch's per-call overhead)."""
        w1, b1, w2, b2 = (t[k].numpy().copy() for t in self.unflatten(self._detached))
        return NumpyMLP(w1, b1, w2, b2)

    def backward(self, x: torch.Tensor, h: torch.Tensor, grad_y: torch.Tensor, params) -> np.ndarray:
        """d loss / d flat (numpy [n, P]) given d loss / d y (grad_y [n, T, out]) of forward_detached(x, params).

        Written out for the one-hidden-layer MLP: y = relu(x W1 + b1) W2 + b2, so
            dW2 = h^T gy,  db2 = sum_t gy,  gh = gy W2^T masked by h > 0,  dW1 = x^T gh,  db1 = sum_t gh.
        These are exactly the kernels autograd runs for forward() (bmm backward, threshold_backward,
        sum_to_size for the broadcast bias, slice-gradient accumulation into zeros), so the result is
        bit-identical to torch.autograd.grad on the same loss (tests/test_algorithms.py cross-checks).
        """
        w1, _, w2, _ = params
        n = grad_y.shape[0]
        grad_w2 = h.transpose(1, 2).bmm(grad_y)
        grad_h = grad_y.bmm(self._w2_t if params is self._views else w2.transpose(1, 2))
        grad_pre = torch.ops.aten.threshold_backward(grad_h, h, 0)     # ReLU'
        grad_w1 = x.transpose(1, 2).bmm(grad_pre)
        out = np.concatenate([g.numpy().reshape(n, -1) for g in
                              (grad_w1, _bias_grad(grad_pre), grad_w2, _bias_grad(grad_y))], axis=1)
        out += 0.0   # autograd accumulates the four slices into zeros, which turns a -0 into +0
        return out


def _bias_grad(g: torch.Tensor) -> torch.Tensor:
    """Gradient of a bias broadcast over the T axis: autograd's sum_to_size (no reduction if T == 1)."""
    return g.sum(dim=1) if g.shape[1] != 1 else g.squeeze(1)


class NumpyMLP:
    """One frozen MLP of a BatchedMLP in numpy: in -> h (ReLU) -> out, then softmax.

    For acting in a lockstep loop, where one torch call per tiny op costs more than the maths.
    Its probabilities equal the torch kernels' to within a few ulps (numpy's matmul and exp
    round differently from torch's); tests/test_frozen_policy.py checks 1e-12.
    """

    def __init__(self, w1: np.ndarray, b1: np.ndarray, w2: np.ndarray, b2: np.ndarray):
        self.w1, self.b1, self.w2, self.b2 = w1, b1, w2, b2   # [in, h], [h], [h, out], [out]

    def probs(self, x: np.ndarray) -> np.ndarray:
        """x [n, in] -> softmax of the output [n, out]."""
        h = x @ self.w1
        h += self.b1
        np.maximum(h, 0.0, out=h)
        y = h @ self.w2
        y += self.b2
        y -= y.max(axis=-1, keepdims=True)
        np.exp(y, out=y)
        y /= y.sum(axis=-1, keepdims=True)
        return y
