"""The exponential weights in the log domain (weights.log_domain_shift): |beta R| up to 1,000.

Acrobot-like episodes (reward -1 or -2 per step, gamma = 1, 500 steps: returns of -500 / -1,000)
and R-AC TD errors of +-1,000, with beta = +-1. In each case the literal formula, as
reference.py computes it, overflows or loses the update (torch.optim.Adam then moves nothing, or
the parameters become inf/NaN); the core's first step is finite and moves every parameter by
lr against the sign of the literal gradient (Adam's first step is lr sign(g) up to eps, and a
positive rescaling of the loss does not change that sign), and the metrics report the literal
log-weights. No ROS.
"""
import math

import numpy as np
import pytest
import torch

from rsrl_agent_node.algorithms import make_agents
from rsrl_agent_node.algorithms import reference as ref

torch.set_num_threads(1)
D, A, H, LR = 3, 2, 8, 0.01


def layout(net):
    """A reference nn.Sequential's parameters (or gradients) in the core's [W1, b1, W2, b2] layout."""
    return torch.cat([p.reshape(-1) for p in (net[0].weight.t(), net[0].bias, net[2].weight.t(), net[2].bias)])


def layout_grad(net):
    return torch.cat([g.reshape(-1) for g in (net[0].weight.grad.t(), net[0].bias.grad, net[2].weight.grad.t(),
                                              net[2].bias.grad)])


def play(agents, states, actions_out, rewards):
    """One episode through act/observe; terminates at its last step."""
    T = len(rewards)
    for t in range(T):
        actions_out.append(int(agents.act(states[t][None])[0]))
        agents.observe([rewards[t]], states[(t + 1) % T][None], [t == T - 1], [False])


def literal_alg1_gradient(agent, states, actions, rewards, beta, log_scale):
    """d/d theta of -sum_t (1/beta) e^{beta R_t - log_scale} log pi(a_t|s_t) (gamma = 1), computed
    here term by term with the reference's network and autograd: the literal gradient divided by
    e^{log_scale} > 0 (the same direction; log_scale = 0 where float64 holds the literal one)."""
    net = ref.make_mlp(D, H, A, torch.Generator().manual_seed(0))
    with torch.no_grad():
        w1, b1, w2, b2 = agent.actor.unflatten(agent.actor.flat)
        net[0].weight.copy_(w1[0].t()); net[0].bias.copy_(b1[0]); net[2].weight.copy_(w2[0].t()); net[2].bias.copy_(b2[0])
    R = np.cumsum(np.asarray(rewards)[::-1])[::-1]                        # gamma = 1
    log_pi = ref.log_pi(net, torch.as_tensor(np.asarray(states)), torch.as_tensor(actions))
    weights = torch.as_tensor(np.exp(beta * R - log_scale) / beta)
    (-(weights * log_pi).sum()).backward()
    return layout_grad(net)


T = 500
CASES = [   # (rewards, beta): max_t beta R_t, and what the literal update does
    ([-1.0] * T, -1.0),            # beta R_t in [1, 500]: e^{500} fits float64, Adam's v = g^2 ~ e^{1000} does not
    ([-2.0] * T, -1.0),            # beta R_0 = 1,000: e^{1000} itself overflows
    ([+2.0] * T, +1.0),            # the same, risk-seeking with positive rewards
    ([0.0] * (T - 1) + [-1000.0], +1.0),   # every beta R_t = -1,000: e^{-1000} = 0, the update vanishes
]


@pytest.mark.parametrize("rewards,beta", CASES, ids=["acrobot-500", "acrobot-1000", "seeking-1000", "all-minus-1000"])
def test_alg1_step_is_finite_and_in_the_literal_direction(rewards, beta):
    states = np.random.default_rng(0).normal(size=(T, D))
    agent = make_agents("r_reinforce", D, A, H, beta=beta, gamma=1.0, lr_actor=LR, seed=4)
    before = agent.actor.flat.detach()[0].clone()
    actions: list = []
    play(agent, states, actions, rewards)
    step = agent.actor.flat.detach()[0] - before
    assert torch.isfinite(agent.actor.flat).all() and int(agent.updates[0]) == 1
    beta_R = beta * np.cumsum(rewards[::-1])[::-1]                          # beta R_t (gamma = 1)
    largest = float(beta_R.max())
    direction = literal_alg1_gradient(agent_at(before, beta), states, actions, rewards, beta, largest)
    big = direction.abs() > 1e-6 * direction.abs().max()
    assert big.sum() > 10
    assert torch.equal(torch.sign(step[big]), -torch.sign(direction[big]))    # the literal direction
    # Adam's first step is lr g / (|g| + eps): lr wherever |g| is well above eps (here |g| <~ 1)
    clear = direction.abs() > 1e-4
    np.testing.assert_allclose(step[clear].abs().numpy(), LR, rtol=1e-3)
    assert float(step.abs().max()) <= LR * (1 + 1e-12)
    # the literal weights: log|w| = beta R_t - log|beta|, reported as such
    m = agent.metrics
    assert m["log_weight_max"][0] == pytest.approx(largest - math.log(abs(beta)))
    assert m["log_weight_min"][0] == pytest.approx(float(beta_R.min()) - math.log(abs(beta)))
    assert np.isfinite(m["actor_grad_norm"][0]) and m["actor_grad_norm"][0] > 0


def literal_weights(form, rewards, beta):
    """The literal per-step weights of an R-REINFORCE form (gamma = 1) times e^{-c}, c the largest
    log-weight exponent, computed here from the formulas in logs (numpy); and c."""
    r = np.asarray(rewards)
    R = np.cumsum(r[::-1])[::-1]                                           # R_t (gamma = 1)
    P = R[0] - R                                                           # rewards before t
    with np.errstate(divide="ignore"):
        if form == "exact":        # (1/beta)(e^{beta R_0} - e^{beta P_t}) = e^{beta P_t} expm1(beta R_t) / beta
            bR = beta * R
            exponent = beta * P + np.where(bR > 30, bR, np.log(np.abs(np.expm1(np.minimum(bR, 30.0)))))
            c = float(exponent.max())
            return np.sign(bR) * np.exp(exponent - c) / beta, c
        if form == "exact_whole":  # (1/beta) e^{beta R_0} at every step
            c = float(beta * R[0])
            return np.full(len(R), 1.0 / beta), c
    c = float((beta * R).max())    # the authors': beta e^{beta R_t}, averaged over the T steps
    return beta * np.exp(beta * R - c) / len(R), c


@pytest.mark.parametrize("rewards,beta", CASES, ids=["acrobot-500", "acrobot-1000", "seeking-1000", "all-minus-1000"])
@pytest.mark.parametrize("options", [dict(weight_form="exact"), dict(weight_form="exact_whole"), dict(variant="authors")],
                         ids=["exact", "exact_whole", "authors"])
def test_other_reinforce_weights_step_finite_in_the_literal_direction(rewards, beta, options):
    """The unbiased forms of Alg. 1 and the authors' REINFORCE in the same four episodes: a finite
    first step against the sign of the literal gradient (up to the positive factor e^{-c})."""
    states = np.random.default_rng(0).normal(size=(T, D))
    agent = make_agents("r_reinforce", D, A, H, beta=beta, gamma=1.0, lr_actor=LR, seed=4, **options)
    before = agent.actor.flat.detach()[0].clone()
    actions: list = []
    play(agent, states, actions, rewards)
    step = agent.actor.flat.detach()[0] - before
    assert torch.isfinite(agent.actor.flat).all() and int(agent.updates[0]) == 1
    weights, _ = literal_weights(options.get("weight_form", "authors"), rewards, beta)
    net = ref.make_mlp(D, H, A, torch.Generator().manual_seed(0))
    with torch.no_grad():
        w1, b1, w2, b2 = agent_at(before, beta).actor.unflatten(before[None])
        net[0].weight.copy_(w1[0].t()); net[0].bias.copy_(b1[0]); net[2].weight.copy_(w2[0].t()); net[2].bias.copy_(b2[0])
    log_pi = ref.log_pi(net, torch.as_tensor(states), torch.as_tensor(actions))
    (-(torch.as_tensor(weights) * log_pi).sum()).backward()
    direction = layout_grad(net)
    big = direction.abs() > 1e-6 * direction.abs().max()
    assert big.sum() > 10
    assert torch.equal(torch.sign(step[big]), -torch.sign(direction[big]))
    assert float(step.abs().max()) <= LR * (1 + 1e-12) and float(step.abs().max()) > 0.5 * LR


def agent_at(flat_row, beta):
    """A K = 1 agent whose actor holds the given parameters (to recompute the literal gradient)."""
    agent = make_agents("r_reinforce", D, A, H, beta=beta, gamma=1.0, lr_actor=0.0, seed=4)
    with torch.no_grad():
        agent.actor.flat[0] = flat_row
    return agent


def test_the_literal_update_is_lost_where_the_core_moves():
    """Rewards -1 for 500 steps, beta = -1: reference.py's Alg. 1 with torch.optim.Adam does not
    move at all (g^2 overflows Adam's second moment, so every step is m / inf = 0)."""
    states = np.random.default_rng(0).normal(size=(T, D))
    agent = make_agents("r_reinforce", D, A, H, beta=-1.0, gamma=1.0, lr_actor=LR, seed=4)
    reference = ref.RReinforce(D, A, H, beta=-1.0, gamma=1.0, lr_actor=LR, seed=4)
    assert torch.equal(layout(reference.actor).detach(), agent.actor.flat.detach()[0])
    actions: list = []
    play(agent, states, actions, [-1.0] * T)
    reference.update(states, actions, [-1.0] * T)
    start = layout(ref.RReinforce(D, A, H, beta=-1.0, gamma=1.0, lr_actor=LR, seed=4).actor).detach()
    assert torch.equal(layout(reference.actor).detach(), start)                        # the update is lost
    moved = (agent.actor.flat.detach()[0] - start).abs()
    assert bool((moved > 0).all()) and float(moved.median()) == pytest.approx(LR, rel=1e-3)   # ours: lr each


@pytest.mark.parametrize("beta,reward", [(-1.0, -1000.0), (1.0, 1000.0), (1.0, -1000.0), (-1.0, 1000.0)])
def test_r_ac_step_with_td_errors_of_1000_is_finite_and_in_the_literal_direction(beta, reward):
    """One terminal step with reward +-1,000: delta ~ reward, the weights
    e^{beta v} phi(delta) and e^{2 beta v} phi(delta) have the sign of delta and for beta delta = 1,000
    overflow literally (reference.py's R-AC then leaves inf/NaN parameters). Adam's first step moves
    the taken action's logit bias by +lr sign(delta), the other by -lr sign(delta), and the critic's
    output bias by +lr sign(delta) (the loss is -w v(s_t))."""
    s = np.array([0.3, -0.2, 0.5])
    agent = make_agents("r_ac", D, A, H, beta=beta, gamma=0.99, lr_actor=LR, lr_critic=LR, seed=2)
    actor_bias = agent.actor.params[3][0].detach().clone()
    critic_bias = agent.critic.params[3][0].detach().clone()
    a = int(agent.act(s[None])[0])
    agent.observe([reward], s[None], [True], [False])
    assert torch.isfinite(agent.actor.flat).all() and torch.isfinite(agent.critic.flat).all()
    sign = np.sign(reward)
    expected = np.where(np.arange(A) == a, LR * sign, -LR * sign)
    np.testing.assert_allclose((agent.actor.params[3][0] - actor_bias).detach().numpy(), expected, rtol=1e-6)
    np.testing.assert_allclose((agent.critic.params[3][0] - critic_bias).detach().numpy(), [LR * sign], rtol=1e-6)
    m = agent.metrics
    assert m["td_error_abs"][0] == pytest.approx(abs(reward), rel=1e-2)
    if beta * reward > 0:      # log|phi(delta)| ~ beta delta - log|beta| = ~1,000: reported, not overflowed
        assert m["log_weight_max"][0] == pytest.approx(1000.0, rel=1e-2)
        reference = ref.RActorCritic(D, A, H, beta=beta, gamma=0.99, lr_actor=LR, lr_critic=LR, seed=2)
        reference.update(s, a, reward, s, True, 0)
        assert not all(torch.isfinite(p).all() for p in reference.actor.parameters())
