"""The batched core's weights written in torch, term by term: the reference side of
tests/test_algorithms.py::test_closed_form_gradients_equal_autograd.

The core computes these in numpy (rsrl_agent_node.algorithms.weights); autograd on the losses
built from these must give the core's gradients bit for bit.
"""
import torch

from rsrl_agent_node.algorithms.weights import _safe_beta


def phi_scaled(x: torch.Tensor, beta: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
    """phi_beta(x) * e^{-c} without forming e^{beta x} or e^{-c} separately when they are huge.

    For beta x > 1 it is (e^{beta x - c} - e^{-c}) / beta (no cancellation: e^{beta x} > e);
    otherwise expm1(beta x) e^{-c} / beta (expm1 is bounded by e - 1 there and exact near 0).
    beta == 0 gives x e^{-c}. All arguments broadcast.
    """
    beta = beta.expand_as(x)
    c = c.expand_as(x)
    bx = beta * x
    big = bx > 1.0
    bs = _safe_beta(beta)
    # keep the unused branch finite so torch.where's backward/forward never meets inf * 0
    bx_small = torch.where(big, torch.zeros_like(bx), bx)
    bx_big = torch.where(big, bx, torch.zeros_like(bx))
    small_val = torch.expm1(bx_small) * torch.exp(-c) / bs
    big_val = (torch.exp(bx_big - c) - torch.exp(-c)) / bs
    nonzero_beta = torch.where(big, big_val, small_val)
    return torch.where(beta == 0, x * torch.exp(-c), nonzero_beta)


def reward_to_go(rewards: torch.Tensor, valid: torch.Tensor, gamma: float) -> torch.Tensor:
    """R_t = sum_{t'>=t} gamma^{t'-t} r_{t'} over the valid (unpadded) steps; rewards, valid [K, T]."""
    r = torch.where(valid, rewards, torch.zeros_like(rewards))
    R = torch.zeros_like(r)
    running = torch.zeros_like(r[:, 0])
    for t in range(r.shape[1] - 1, -1, -1):
        running = r[:, t] + gamma * running
        R[:, t] = running
    return torch.where(valid, R, torch.zeros_like(R))


def r_reinforce_unit(R: torch.Tensor, valid: torch.Tensor, beta: torch.Tensor) -> torch.Tensor:
    """Per-episode unit c_k = max(0, max_t beta_k R_t) over valid steps; R [K, T], beta [K]."""
    bR = torch.where(valid, beta.unsqueeze(1) * R, torch.full_like(R, -float("inf")))
    return bR.max(dim=1).values.clamp(min=0.0)


def r_reinforce_weights(R: torch.Tensor, valid: torch.Tensor, beta: torch.Tensor, gamma: float,
                        c: torch.Tensor) -> torch.Tensor:
    """Normalised R-REINFORCE weights gamma^t phi_beta(R_t) e^{-c_k} (0 on padding); [K, T]."""
    T = R.shape[1]
    gamma_t = gamma ** torch.arange(T, dtype=R.dtype)
    w = gamma_t.unsqueeze(0) * phi_scaled(R, beta.unsqueeze(1), c.unsqueeze(1))
    return torch.where(valid, w, torch.zeros_like(w))


def td_error(r: torch.Tensor, v_s: torch.Tensor, v_next: torch.Tensor, terminated: torch.Tensor,
             gamma: float) -> torch.Tensor:
    """delta = r + gamma v(s') - v(s), with v(s') := 0 (Vbar = 1) at a true terminal state."""
    v_next = torch.where(terminated, torch.zeros_like(v_next), v_next)
    return r + gamma * v_next - v_s
