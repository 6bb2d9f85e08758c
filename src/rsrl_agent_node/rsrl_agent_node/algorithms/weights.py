r"""The exponential-criterion maths: phi_beta, reward-to-go, and the per-step update weights.

Notation
--------
    phi_beta(x) = expm1(beta x) / beta   (beta != 0),     phi_0(x) = x.
phi is continuous in beta (expm1(beta x)/beta -> x as beta -> 0), has the sign of x, and is
the paper's (1/beta) e^{beta x} minus the constant 1/beta. The
beta == 0 branch is selected *exactly* with torch.where on a per-agent beta tensor -- never by
substituting a tiny beta -- so a batch can mix risk-neutral and risk-sensitive agents.

R-REINFORCE (Alg. 1): two forms of the weight, `weight_form`
-----------------------------------------------------------
With R_t = sum_{t'>=t} gamma^{t'-t} r_{t'}, Alg. 1's ascent direction is
    g  = sum_t gamma^t (1/beta) e^{beta R_t} grad log pi(a_t|s_t)             ("alg1", default)
and the centred form subtracts the constant 1/beta:
    g' = sum_t gamma^t phi_beta(R_t) grad log pi = g - (1/beta) sum_t gamma^t grad log pi   ("centred").
Both have the same expectation (E[grad log pi(a_t|s_t) | s_t] = 0: 1/beta is a constant
baseline) but not the same variance:
  * "alg1" is the paper's algorithm. For beta < 0 its weights (1/beta) e^{beta R} lie in
    [1/beta, 0): the exponential centres them by itself -- the paper's "natural baseline"
    (Remark after eq. (product)), and it learns better. Measured here (CartPole, 200-step cap,
    beta = -0.1, 30 seeds, 600 episodes, batched): episodes until the 50-episode average first
    reaches 150, median, "alg1" vs "centred": 312 vs 417 (lr 0.005), 202 vs 339 (lr 0.01); mean
    return of the last 100 episodes 190 vs 153-158. (Risk-neutral REINFORCE, lr 0.01: 214, 174.)
  * "centred" is continuous in beta: beta -> 0 is exactly REINFORCE with weight R_t, whereas
    "alg1"'s constant 1/beta grows without bound as beta -> 0 (zero mean, unbounded variance:
    at beta = 1e-6 the sample gradient is 1e6 sum grad log pi, noise). Use it for |beta| << 1/R.
beta = 0 is plain REINFORCE (weight R_t) in both forms, chosen exactly.

R-AC (Alg. 2)
-------------
The critic outputs v_w(s) in reward units and Vbar(s) = exp(beta v(s)) > 0 for every beta
(v is the certainty equivalent (1/beta) log E[e^{beta R}], which at beta = 0 is the ordinary
value, so one parametrisation serves all betas). With the TD error
    delta_t = r_t + gamma v(s_{t+1}) - v(s_t)
(v(s_{t+1}) := 0 at a true terminal, i.e. Vbar = 1; bootstrapped at a time-limit truncation),
    Rhat_beta = beta r_t + gamma log Vbar(s_{t+1}) = beta (r_t + gamma v(s_{t+1})),
    e^{Rhat_beta} - Vbar(s_t) = e^{beta v(s_t)} (e^{beta delta_t} - 1) = e^{beta v(s_t)} beta phi_beta(delta_t).
Actor:  theta += alpha gamma^t (1/beta)(e^{Rhat} - Vbar(s_t)) grad log pi
                = alpha gamma^t e^{beta v(s_t)} phi_beta(delta_t) grad log pi.
        NOTE: the paper prints 1/|beta|. For beta < 0 that ascends the wrong way once
        Vbar(terminal) = 1 (the authors' code pairs 1/|beta| with Vbar(terminal) = relu(0)+1e-15,
        which flips the ordering back). 1/beta is the gradient of the paper's objective
        (1/beta) E[e^{beta R}] and makes beta -> 0 the risk-neutral online actor-critic (eq. ac).
Critic: Alg. 2's w += alpha_bar gamma^t (e^{Rhat} - Vbar(s_t)) grad Vbar(s_t)
                = alpha_bar gamma^t beta^2 e^{2 beta v(s_t)} phi_beta(delta_t) grad v(s_t).
        We drop the constant beta^2 (a constant loss scale, removed by Adam up to eps; keeping it
        would stall the critic for small beta since the step vanishes like beta^2), so at
        beta = 0 it is exactly the OAC critic step delta grad v.

Units (numerical safety for |beta R| >= 100)
--------------------------------------------
Each update's gradient is carried as g_unit * e^{c} with c per agent: the loss we
differentiate is the literal one times e^{-c}, formed in the log domain so no e^{+-100}
is ever materialised, and BatchedAdam re-expresses its moments when c changes (see
batched_adam.py). Adam is scale-invariant up to eps, so this is the same algorithm in other units
and keeps its trajectory and optimum. Units used:
    R-REINFORCE actor: c = max(0, max_t beta R_t)  (per episode; 0 when every beta R_t <= 0,
                       e.g. beta <= 0 with non-negative rewards, where |phi| <= 1/|beta| or <= R,
                       and the "alg1" weight |e^{beta R}/beta| <= 1/|beta|)
    R-AC actor:        c = beta v(s_t) + t log gamma   -> normalised weight phi_beta(delta_t)
    R-AC critic:       c = 2 beta v(s_t) + t log gamma -> normalised weight phi_beta(delta_t)
"""
from __future__ import annotations

import numpy as np
import torch


def _safe_beta(beta: torch.Tensor) -> torch.Tensor:
    return torch.where(beta == 0, torch.ones_like(beta), beta)


def phi(x: torch.Tensor, beta: torch.Tensor) -> torch.Tensor:
    """phi_beta(x) = expm1(beta x)/beta, and exactly x where beta == 0 (beta broadcasts against x)."""
    beta = torch.as_tensor(beta, dtype=x.dtype).expand_as(x) if not torch.is_tensor(beta) else beta.expand_as(x)
    return torch.where(beta == 0, x, torch.expm1(beta * x) / _safe_beta(beta))


def reward_to_go_prefix(rewards: np.ndarray, lengths: np.ndarray, gamma: float) -> np.ndarray:
    """reward_to_go() for episodes that occupy the first lengths[k] steps of row k (numpy [n, T]).

    The same recursion R_t = r_t + gamma R_{t+1} (R_{T_k} = 0) in the same order, so the same bits;
    only cheaper: per episode in Python floats (cost ~ sum of lengths), or, when many long
    episodes end together, one vectorised step per t over all of them (cost ~ T numpy calls).
    """
    n, T = rewards.shape
    R = np.zeros((n, T))
    episode_lengths = [int(L) for L in lengths]
    if 16 * sum(episode_lengths) < 250 * T:
        gamma = float(gamma)
        for k, (row, L) in enumerate(zip(rewards.tolist(), episode_lengths)):
            running, out = 0.0, [0.0] * L
            for t in range(L - 1, -1, -1):
                running = row[t] + gamma * running
                out[t] = running
            R[k, :L] = out
        return R
    r = np.where(np.arange(T) < np.asarray(episode_lengths)[:, None], rewards, 0.0).T.copy()   # [T, n]
    running_all = np.zeros(n)
    out_all = R.T                                                         # a view: writes land in R
    for t in range(T - 1, -1, -1):
        running_all = r[t] + gamma * running_all
        out_all[t] = running_all
    return R


_GAMMA_POWERS: dict = {}


def gamma_powers(gamma: float, T: int) -> np.ndarray:
    """gamma^t for t < T, formed as torch's gamma ** arange(T) (memoised per (gamma, T))."""
    key = (float(gamma), int(T))
    g = _GAMMA_POWERS.get(key)
    if g is None:
        if len(_GAMMA_POWERS) > 4096:
            _GAMMA_POWERS.clear()
        g = _GAMMA_POWERS[key] = (gamma ** torch.arange(T, dtype=torch.float64)).numpy()
    return g


def r_reinforce_weights_np(R: np.ndarray, valid: np.ndarray, beta: np.ndarray, gamma: float,
                           c: np.ndarray) -> np.ndarray:
    """Normalised R-REINFORCE weights gamma^t phi_beta(R_t) e^{-c_k} (0 on padding); [K, T].

    phi_beta(x) e^{-c} without forming e^{beta x} or e^{-c} separately when they are huge: for
    beta x > 1 it is (e^{beta x - c} - e^{-c}) / beta (no cancellation: e^{beta x} > e);
    otherwise expm1(beta x) e^{-c} / beta (expm1 is bounded by e - 1 there and exact near 0);
    beta == 0 gives x e^{-c}. A branch no element selects is skipped. exp and expm1 stay torch
    calls, so the same formula in torch (tests/torch_weights.py) gives the same bits, which the
    closed-form-vs-autograd test relies on.
    """
    emc = torch.exp(torch.from_numpy(-c)).numpy()[:, None]          # e^{-c}
    zero = beta == 0
    if zero.all():
        phi_c = R * emc
    else:
        bs = np.where(zero, 1.0, beta)[:, None]
        bx = beta[:, None] * R
        big = bx > 1.0
        if big.any():
            small = torch.expm1(torch.from_numpy(np.where(big, 0.0, bx))).numpy() * emc / bs
            large = (torch.exp(torch.from_numpy(np.where(big, bx, 0.0) - c[:, None])).numpy() - emc) / bs
            phi_c = np.where(big, large, small)
        else:
            phi_c = torch.expm1(torch.from_numpy(bx)).numpy() * emc / bs
        if zero.any():
            phi_c = np.where(zero[:, None], R * emc, phi_c)
    return np.where(valid, gamma_powers(gamma, R.shape[1]) * phi_c, 0.0)


WEIGHT_FORMS = ("alg1", "centred")


def alg1_constant_np(valid: np.ndarray, beta: np.ndarray, gamma: float, c: np.ndarray) -> np.ndarray:
    """gamma^t (1/beta) e^{-c_k}: what "alg1" adds to the centred weights (0 where beta == 0
    or on padding), so that gamma^t phi_beta(R_t) e^{-c} + this = gamma^t (1/beta) e^{beta R_t - c}."""
    per_agent = np.where(beta != 0, np.exp(-c) / np.where(beta == 0, 1.0, beta), 0.0)
    return np.where(valid, gamma_powers(gamma, valid.shape[1]) * per_agent[:, None], 0.0)
