"""Batched one-hidden-layer MLPs: K independent networks held in [K, ...] tensors.

Agent k's layer weights are W[k] with shape [in, out]; a forward pass is a torch.bmm over the
leading agent dimension, so K agents cost one kernel call rather than K. Everything is float64:
the nets are tiny (4-16-2), so it costs nothing, and it leaves headroom for the e^{+-100} factors
that the exponential criterion produces (see weights.py).

Initialisation: agent k is initialised exactly as a K = 1 agent with seed_k -- each agent draws
from its own torch.Generator seeded with seed_k, using the nn.Linear default init
(kaiming_uniform(a=sqrt(5)) for weights == U(-1/sqrt(fan_in), 1/sqrt(fan_in)), same bound for bias).

A Gaussian policy's actor (distributions.DiagonalGaussian) is the same network, its output the
mean, plus one more parameter block: the state-independent log standard deviation log_std [out],
which starts at a constant (no draw, so the network's weights are those of the same seed's
discrete-shaped net) and is learnt with the rest.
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
    """K MLPs in -> h (ReLU) -> out, all parameters in one [K, P] tensor `flat`.

    Row k of `flat` is agent k's network: W1 [in, h], b1 [h], W2 [h, out], b2 [out], flattened in
    that order (`unflatten` gives the [K, ...] views). The four layers are autograd leaves
    (`layers`: W1 [K, in, h], b1 [K, 1, h], W2 [K, h, out], b2 [K, 1, out]) on flat's memory, so a
    loss built from forward() has per-layer gradients, which flat_grad() lays out like flat: the
    optimiser then steps one [K, P] tensor (on nets this small the cost is per-op overhead, not
    arithmetic). Agent k's rows only depend on agent k's loss, so the gradient of the sum of the K
    agents' losses is every agent's own.
    """

    def __init__(self, in_size: int, hidden: int, out_size: int, generators: Sequence[torch.Generator],
                 log_std: Optional[float] = None):
        self.in_size, self.hidden, self.out_size = int(in_size), int(hidden), int(out_size)
        self.has_log_std = log_std is not None
        w1, b1, w2, b2 = [], [], [], []
        for g in generators:  # one agent at a time, in layer order: identical to a K = 1 build
            a, b = _linear_init(in_size, hidden, g)
            c, d = _linear_init(hidden, out_size, g)
            w1.append(a)
            b1.append(b)
            w2.append(c)
            b2.append(d)
        layers = [torch.stack(t) for t in (w1, b1, w2, b2)]
        if log_std is not None:   # a Gaussian policy's log standard deviation, one per action dimension
            layers.append(torch.full((len(generators), out_size), float(log_std), dtype=DTYPE))
        self.shapes = [tuple(t.shape[1:]) for t in layers]
        self.flat = torch.cat([t.reshape(t.shape[0], -1) for t in layers], dim=1)
        self.num_params = self.flat.shape[1]
        # views of flat (biases as [K, 1, n], to broadcast over T): leaves for the losses, plain
        # tensors for acting. flat is only ever updated in place, so they always see its values.
        self.layers = [view.detach().requires_grad_(True) for view in self._layers(self.flat)]
        self._acting_params = self._layers(self.flat)

    def unflatten(self, flat: torch.Tensor) -> List[torch.Tensor]:
        """Views [W1, b1, W2, b2] ([n, in, h], [n, h], [n, h, out], [n, out]) of a [n, P] tensor,
        and log_std [n, out] after them when the net has one."""
        out, i = [], 0
        for shp in self.shapes:
            n = math.prod(shp)
            out.append(flat[:, i:i + n].reshape((flat.shape[0],) + shp))
            i += n
        return out

    def _layers(self, flat: torch.Tensor) -> List[torch.Tensor]:
        w1, b1, w2, b2, *log_std = self.unflatten(flat)
        return [w1, b1.unsqueeze(1), w2, b2.unsqueeze(1)] + [v.unsqueeze(1) for v in log_std]

    @property
    def log_std(self) -> torch.Tensor:
        """The Gaussian policy's log standard deviation [K, 1, out] (an autograd leaf)."""
        return self.layers[4]

    def flat_grad(self, layer_grads: Sequence[torch.Tensor]) -> torch.Tensor:
        """Gradients of the four layers -> one [K, P] tensor laid out like flat."""
        return torch.cat([g.reshape(self.K, -1) for g in layer_grads], dim=1)

    @property
    def params(self) -> List[torch.Tensor]:
        return self.unflatten(self.flat)

    @property
    def K(self) -> int:
        return self.flat.shape[0]

    def forward(self, x: torch.Tensor, rows: Optional[torch.Tensor] = None) -> torch.Tensor:
        """x [K, D] -> [K, out], or x [K, T, D] -> [K, T, out] (a whole padded episode per agent).

        With rows (int64 [n]) only those agents are evaluated (x then has n rows); autograd still
        reaches the full layers (zero gradient for the other agents).
        """
        w1, b1, w2, b2 = self.layers[:4] if rows is None else [p[rows] for p in self.layers[:4]]
        squeeze = x.dim() == 2
        if squeeze:
            x = x.unsqueeze(1)
        h = torch.relu(torch.baddbmm(b1, x, w1))
        y = torch.baddbmm(b2, h, w2)
        return y.squeeze(1) if squeeze else y

    __call__ = forward

    @torch.no_grad()
    def forward_acting(self, x: torch.Tensor) -> torch.Tensor:
        """forward(x) for x [K, 1, D] without autograd (the acting path)."""
        w1, b1, w2, b2 = self._acting_params[:4]
        h = torch.relu(torch.baddbmm(b1, x, w1))
        return torch.baddbmm(b2, h, w2)

    def numpy_copy(self, k: int = 0) -> NumpyMLP:
        """A frozen numpy copy of agent k's network (acting without torch's per-call overhead)."""
        w1, b1, w2, b2, *log_std = (t[k].numpy().copy() for t in self.unflatten(self.flat.detach()))
        return NumpyMLP(w1, b1, w2, b2, log_std[0] if log_std else None)


class NumpyMLP:
    """One frozen MLP of a BatchedMLP in numpy: in -> h (ReLU) -> out (then softmax: probs).

    For acting in a lockstep loop, where one torch call per tiny op costs more than the maths.
    Its probabilities equal the torch kernels' to within a few ulps (numpy's matmul and exp
    round differently from torch's); tests/test_frozen_policy.py checks 1e-12. A Gaussian
    policy's net also holds log_std [out].
    """

    def __init__(self, w1: np.ndarray, b1: np.ndarray, w2: np.ndarray, b2: np.ndarray,
                 log_std: Optional[np.ndarray] = None):
        self.w1, self.b1, self.w2, self.b2 = w1, b1, w2, b2   # [in, h], [h], [h, out], [out]
        self.log_std = log_std

    def outputs(self, x: np.ndarray) -> np.ndarray:
        """x [n, in] -> the network's output [n, out] (a Gaussian policy's mean)."""
        h = x @ self.w1
        h += self.b1
        np.maximum(h, 0.0, out=h)
        y = h @ self.w2
        y += self.b2
        return y

    def probs(self, x: np.ndarray) -> np.ndarray:
        """x [n, in] -> softmax of the output [n, out]."""
        y = self.outputs(x)
        y -= y.max(axis=-1, keepdims=True)
        np.exp(y, out=y)
        y /= y.sum(axis=-1, keepdims=True)
        return y
