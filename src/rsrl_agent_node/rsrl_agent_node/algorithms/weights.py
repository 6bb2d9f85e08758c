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

Alg. 1 is not the gradient of its own objective J = (1/beta) E[e^{beta R_0}]: step t's weight lacks
the factor e^{beta P_t} of the discounted rewards before t, P_t = sum_{t' < t} gamma^{t'} r_{t'},
which Alg. 1 treats as a constant (tests/test_claims_alg1_gradient.py: in a two-step example its
expected update is 0.2661, the exact gradient 0.2162). Two unbiased forms, the ablation of issue 34:
    "exact":       w_t = (1/beta)(e^{beta R_0} - e^{beta P_t}) = e^{beta P_t} phi_beta(gamma^t R_t)
                   (causal: subtracting a function of the past keeps the estimator unbiased and
                   removes what a_t cannot have caused; beta -> 0 gives gamma^t R_t, REINFORCE)
    "exact_whole": w_t = (1/beta) e^{beta R_0} for every t (the plain score-function estimator)
Both carry their discount inside (no separate gamma^t factor); beta = 0 is gamma^t R_t in both.

The authors' released REINFORCE (variant "authors", risk objective 'BETA'): weight
beta e^{beta R_t} (beta, not 1/beta), no gamma^t, the loss averaged over the episode's steps.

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

The log domain (numerical safety for |beta R| up to 1,000 and beyond)
---------------------------------------------------------------------
e^{beta R} overflows float64 for beta R > 709, and Adam squares the gradient, so its second
moment overflows from beta R ~ 350; for beta R below about log(eps) = -18.4 the literal gradient
is smaller than Adam's eps = 1e-8 and the step shrinks towards zero, and from -745 the weight
itself is 0: the update is lost. So every update computes its exponents in the log domain and
multiplies its loss by e^{-c}, c = 0 while the update's largest exponent m lies in
LOG_SCALE_RANGE = [log(1e-8), 300] (the literal update, what reference.py computes) and c = m
outside it (the largest weight then has exponent 0). Exponents m per update:
    R-REINFORCE "alg1":    m = max_t beta R_t over the episode
    R-REINFORCE "centred": m = max_t beta R_t, shifted only above the range (its weights tend to
                           -1/beta, not 0, as beta R -> -inf: nothing is lost below)
    R-REINFORCE "exact":   m = max_t beta P_t + log|e^{beta gamma^t R_t} - 1|
    R-REINFORCE "exact_whole", and the authors' REINFORCE: m = beta R_0, m = max_t beta R_t
    R-AC actor:            m = beta v(s_t) + t log gamma      (weight gamma^t e^{beta v} phi(delta))
    R-AC critic:           m = 2 beta v(s_t) + t log gamma    (weight gamma^t e^{2 beta v} phi(delta))
What the factor e^{-c} does: it scales one update's loss by a positive constant, so that update's
gradient keeps its direction; Adam's first step is invariant to it (up to eps); later steps mix the
rescaled gradient into Adam's moments with weight e^{-c} relative to the literal one, which float64
could not have held. docs/maths.md says more.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch


def _safe_beta(beta: torch.Tensor) -> torch.Tensor:
    return torch.where(beta == 0, torch.ones_like(beta), beta)


def phi(x: torch.Tensor, beta: torch.Tensor) -> torch.Tensor:
    """phi_beta(x) = expm1(beta x)/beta, and exactly x where beta == 0 (beta broadcasts against x)."""
    beta = torch.as_tensor(beta, dtype=x.dtype)
    zero = beta == 0
    if bool(zero.all()):
        return x.clone()
    return torch.where(zero, x, torch.expm1(beta * x) / _safe_beta(beta))


def np_log_abs_expm1(x: np.ndarray) -> np.ndarray:
    """log|e^x - 1| (numpy) without overflow (x > 30: x, exact to e^{-30}); -inf at x = 0."""
    with np.errstate(divide="ignore", over="ignore"):
        return np.where(x > 30, x, np.log(np.abs(np.expm1(np.minimum(x, 30.0)))))


def log_abs_phi(x: np.ndarray, beta: np.ndarray) -> np.ndarray:
    """log|phi_beta(x)| (numpy) without overflow: log|expm1(beta x)| - log|beta|, log|x| at beta = 0
    (-inf where x = 0). phi_beta(x) has the sign of x."""
    zero = beta == 0
    bx = beta * x
    with np.errstate(divide="ignore", over="ignore"):
        return np.where(zero, np.log(np.abs(x)), np_log_abs_expm1(bx) - np.log(np.abs(np.where(zero, 1.0, beta))))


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


def gamma_powers(gamma: float, T: int) -> torch.Tensor:
    """gamma^t for t < T (memoised per (gamma, T))."""
    key = (float(gamma), int(T))
    g = _GAMMA_POWERS.get(key)
    if g is None:
        if len(_GAMMA_POWERS) > 4096:
            _GAMMA_POWERS.clear()
        g = _GAMMA_POWERS[key] = gamma ** torch.arange(T, dtype=torch.float64)
    return g


# exponents m of an update's weights for which the literal weights are used (c = 0); see above
LOG_SCALE_RANGE = (math.log(1e-8), 300.0)


def log_domain_shift(m, lower: bool = True):
    """c = 0 where the largest exponent m lies in LOG_SCALE_RANGE, else c = m (lower=False: only
    above the range). numpy or torch, elementwise."""
    low, high = LOG_SCALE_RANGE
    outside = (m > high) | (m < low) if lower else m > high
    return m * outside     # m where outside, else exactly 0


def log_abs_expm1(x: torch.Tensor) -> torch.Tensor:
    """log|e^x - 1| without overflow (x > 30: x, exact to e^{-30})."""
    return torch.where(x > 30, x, torch.log(torch.abs(torch.expm1(torch.clamp(x, max=30.0)))))


WEIGHT_FORMS = ("alg1", "centred", "exact", "exact_whole")


def _past_rewards(R: Any, discount: Any) -> Any:
    """P_t = sum_{t' < t} gamma^{t'} r_{t'} = R_0 - gamma^t R_t, [n, T] (numpy or torch)."""
    return R[:, :1] - discount * R


def r_reinforce_weights(R: np.ndarray, valid: np.ndarray, beta: np.ndarray, gamma: float,
                        weight_form: str) -> np.ndarray:
    """Alg. 1's per-step weights gamma^t w(R_t) e^{-c} (0 on padding), numpy [n, T].

    R, valid [n, T] (reward-to-go, mask of real steps), beta [n, 1]:
        "alg1":    w(R) = (1/beta) e^{beta R}          "centred": w(R) = (e^{beta R} - 1) / beta
    and w(R) = R where beta == 0 (both forms). c per episode: log_domain_shift of max_t beta R_t.
    The exact forms (see the top of this file) carry their discount inside.
    """
    if weight_form in ("exact", "exact_whole"):
        return exact_weights(R, valid, beta, gamma, weight_form)
    discount = gamma_powers(gamma, R.shape[1]).numpy()                      # gamma^t
    zero = beta == 0
    safe_beta = np.where(zero, 1.0, beta)
    bR = beta * R
    largest = np.where(valid, bR, -np.inf).max(axis=1, keepdims=True)       # max_t beta R_t
    with np.errstate(over="ignore", invalid="ignore"):
        if weight_form == "alg1":
            c = np.where(zero, 0.0, log_domain_shift(largest))
            w = np.exp(bR - c) / safe_beta                                  # (1/beta) e^{beta R - c}
        else:
            c = np.where(zero, 0.0, log_domain_shift(largest, lower=False))
            # (e^{beta R} - 1) e^{-c}: expm1 where c = 0 (exact near beta R = 0), two exps where shifted
            w = np.where(c == 0, np.expm1(bR), np.exp(bR - c) - np.exp(-c)) / safe_beta
    w = np.where(zero, R, w)
    return np.where(valid, discount * w, 0.0)


def exact_weights(R: np.ndarray, valid: np.ndarray, beta: np.ndarray, gamma: float,
                  weight_form: str) -> np.ndarray:
    """The unbiased weights w_t e^{-c} of (1/beta) E[e^{beta R_0}]'s gradient, numpy [n, T]:
        "exact":       e^{beta P_t} (e^{beta gamma^t R_t} - 1) / beta     (causal)
        "exact_whole": e^{beta R_0} / beta                                 (every step alike)
    gamma^t R_t where beta == 0; c per episode: log_domain_shift of the largest exponent."""
    discount = gamma_powers(gamma, R.shape[1]).numpy()                      # gamma^t
    zero = beta == 0
    safe_beta = np.where(zero, 1.0, beta)
    own = discount * R                                                      # gamma^t R_t
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        if weight_form == "exact_whole":
            bR0 = beta * R[:, :1]                                           # beta R_0
            c = np.where(zero, 0.0, log_domain_shift(bR0))
            w = np.broadcast_to(np.exp(bR0 - c) / safe_beta, R.shape)
        else:
            b_past = beta * _past_rewards(R, discount)                      # beta P_t
            b_own = beta * own
            exponent = b_past + np_log_abs_expm1(b_own)
            largest = np.where(valid, exponent, -np.inf).max(axis=1, keepdims=True)
            c = np.where(zero | ~np.isfinite(largest), 0.0, log_domain_shift(largest))
            literal = np.exp(b_past) * np.expm1(b_own)
            shifted = np.sign(b_own) * np.exp(exponent - c)
            w = np.where(c == 0, literal, shifted) / safe_beta
    w = np.where(zero, own, w)
    return np.where(valid, w, 0.0)


def r_reinforce_log_weights(R: torch.Tensor, beta: torch.Tensor, gamma: float, weight_form: str) -> torch.Tensor:
    """log|gamma^t w(R_t)| of the literal weights (before any shift), [n, T] (for the metrics)."""
    zero = beta == 0
    safe_beta = torch.where(zero, torch.ones_like(beta), beta)
    log_discount = torch.arange(R.shape[1], dtype=torch.float64) * math.log(gamma)
    if weight_form in ("exact", "exact_whole"):
        discount = torch.exp(log_discount)
        own = discount * R
        if weight_form == "exact_whole":
            log_w = (beta * R[:, :1]).expand_as(R)
        else:
            log_w = beta * _past_rewards(R, discount) + log_abs_expm1(beta * own)
        return torch.where(zero, torch.log(torch.abs(own)), log_w - torch.log(torch.abs(safe_beta)))
    bR = beta * R
    log_w = bR if weight_form == "alg1" else log_abs_expm1(bR)
    log_w = torch.where(zero, torch.log(torch.abs(R)), log_w - torch.log(torch.abs(safe_beta)))
    return log_w + log_discount


def authors_reinforce_weights(R: np.ndarray, valid: np.ndarray, beta: np.ndarray) -> np.ndarray:
    """The authors' REINFORCE weights beta e^{beta R_t - c} (R_t where beta == 0; 0 on padding),
    numpy [n, T], no gamma^t; c per episode: log_domain_shift of max_t beta R_t."""
    zero = beta == 0
    bR = beta * R
    largest = np.where(valid, bR, -np.inf).max(axis=1, keepdims=True)
    with np.errstate(over="ignore", invalid="ignore"):
        c = np.where(zero, 0.0, log_domain_shift(largest))
        w = np.where(zero, R, beta * np.exp(bR - c))
    return np.where(valid, w, 0.0)


def authors_reinforce_log_weights(R: torch.Tensor, beta: torch.Tensor) -> torch.Tensor:
    """log|beta e^{beta R_t}| (log|R_t| where beta == 0), [n, T] (for the metrics)."""
    zero = beta == 0
    return torch.where(zero, torch.log(torch.abs(R)),
                       beta * R + torch.log(torch.abs(torch.where(zero, torch.ones_like(beta), beta))))
