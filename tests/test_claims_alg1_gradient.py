"""Alg. 1 is a biased estimator of the gradient of its own objective (issue 34, item 4).

The two-step example, enumerated exactly: one parameter theta, pi(a = 1) = sigmoid(theta) in every
state, reward r_t = a_t, two steps, gamma = 1, beta = -1, theta = 0. Each of the four episodes
(a_0, a_1) has probability 1/4, so an expectation over episodes is a sum of four terms: no sampling.

* Alg. 1's expected update, E[sum_t gamma^t (1/beta) e^{beta R_t} grad log pi(a_t)], is 0.2661. It
  is computed by the project's reference implementation (algorithms/reference.py, RReinforce with
  weight_form "alg1"): its actor is swapped for the one-parameter policy above and its Adam for plain
  SGD with lr 1, so the parameter change of one `update` on an episode IS that episode's update
  direction. The reference's own weight and loss code does the work.
* The exact gradient of the objective J(theta) = (1/beta) E[e^{beta R_0}] is 0.2162: a central finite
  difference of the enumerated J (plain numpy; the reference has no objective to differentiate).
* Weighting every step by the whole episode's (1/beta) e^{beta R_0} (the score-function estimator of
  that gradient) gives 0.2162 in expectation: plain torch here, and the reference's weight forms
  "exact_whole" and "exact" (causal), the ablation `--weight-form exact`, give it too.

Alg. 1 treats the factor e^{beta * (rewards before t)} as a constant; here it drops e^{-a_0} from the
second step's weight, and the expectation moves from 0.2162 to 0.2661.
"""
import itertools
import math

import numpy as np
import pytest
import torch

from rsrl_agent_node.algorithms import reference as ref

BETA, THETA = -1.0, 0.0
EPISODES = list(itertools.product((0, 1), repeat=2))   # (a_0, a_1); r_t = a_t


def probability(actions, theta):
    p1 = 1.0 / (1.0 + math.exp(-theta))
    return math.prod(p1 if a == 1 else 1.0 - p1 for a in actions)


class OneParameterPolicy(torch.nn.Module):
    """logits [0, theta] whatever the state, so pi(a = 1) = sigmoid(theta)."""

    def __init__(self, theta: float):
        super().__init__()
        self.theta = torch.nn.Parameter(torch.tensor([theta], dtype=ref.DTYPE))

    def forward(self, states):
        zeros = torch.zeros(states.shape[0], 1, dtype=ref.DTYPE)
        return torch.cat([zeros, self.theta.expand(states.shape[0], 1)], dim=1)


def reference_update_direction(actions, theta, weight_form="alg1"):
    """The change of theta when the reference R-REINFORCE updates on this episode with SGD, lr 1."""
    agent = ref.RReinforce(1, 2, hidden=1, beta=BETA, gamma=1.0, lr_actor=1.0, seed=0, weight_form=weight_form)
    agent.actor = OneParameterPolicy(theta)
    agent.actor_opt = torch.optim.SGD(agent.actor.parameters(), lr=1.0)
    states = np.zeros((len(actions), 1))
    agent.update(states, list(actions), [float(a) for a in actions])
    return float(agent.actor.theta.detach()[0]) - theta


def objective(theta):
    """J(theta) = (1/beta) E[e^{beta R_0}], enumerated."""
    return sum(probability(acts, theta) * math.exp(BETA * sum(acts)) for acts in EPISODES) / BETA


def whole_episode_direction(actions, theta):
    """(1/beta) e^{beta R_0} * sum_t grad log pi(a_t), by autograd."""
    th = torch.tensor(theta, dtype=torch.float64, requires_grad=True)
    log_p = sum(torch.nn.functional.logsigmoid(th if a == 1 else -th) for a in actions)
    (math.exp(BETA * sum(actions)) / BETA * log_p).backward()
    return float(th.grad)


def expectation(direction):
    return sum(probability(acts, THETA) * direction(acts, THETA) for acts in EPISODES)


def test_alg1_expected_update_is_not_the_gradient_of_its_objective():
    alg1 = expectation(reference_update_direction)
    h = 1e-6
    exact = (objective(THETA + h) - objective(THETA - h)) / (2 * h)
    whole_episode = expectation(whole_episode_direction)
    assert round(alg1, 4) == 0.2661
    assert round(exact, 4) == 0.2162
    assert round(whole_episode, 4) == 0.2162
    # closed forms: J = -(1 - p + p/e)^2, so dJ/dtheta = 2 (1 - p + p/e)(1 - 1/e) p (1 - p) at p = 1/2
    assert exact == pytest.approx(2 * (0.5 + 0.5 / math.e) * (1 - 1 / math.e) * 0.25, rel=1e-8)
    assert whole_episode == pytest.approx(exact, rel=1e-8)
    assert alg1 - exact == pytest.approx(0.0499, abs=1e-4)


def test_the_bias_is_the_dropped_factor_of_the_past_rewards():
    """Per episode, Alg. 1's second-step weight lacks e^{beta a_0}: restoring it (the causal exact
    form) gives the whole-episode expectation, so the difference is that factor alone."""
    def causal(actions, theta):
        p1 = 1.0 / (1.0 + math.exp(-theta))
        score = [a - p1 for a in actions]                      # d/dtheta log pi(a) = a - sigmoid(theta)
        R = [sum(actions[t:]) for t in range(len(actions))]
        past = [sum(actions[:t]) for t in range(len(actions))]
        return sum(math.exp(BETA * (past[t] + R[t])) / BETA * score[t] for t in range(len(actions)))

    assert expectation(causal) == pytest.approx(expectation(whole_episode_direction), rel=1e-12)
    # and without the factor, by hand, it is what the reference's Alg. 1 computes, episode by episode
    for acts in EPISODES:
        p1 = 0.5
        by_hand = sum(math.exp(BETA * sum(acts[t:])) / BETA * (acts[t] - p1) for t in range(2))
        assert reference_update_direction(acts, THETA) == pytest.approx(by_hand, rel=1e-12)


def test_the_exact_weight_forms_have_the_exact_gradient_in_expectation():
    """The reference's --weight-form exact (causal) and exact_whole on the same example: each
    episode's update is the formula by hand, and their expectation is the exact gradient 0.2162."""
    for acts in EPISODES:
        score = [a - 0.5 for a in acts]                                       # d/dtheta log pi(a) at theta = 0
        R0, past = sum(acts), [sum(acts[:t]) for t in range(2)]
        causal = sum((math.exp(BETA * R0) - math.exp(BETA * past[t])) / BETA * score[t] for t in range(2))
        whole = math.exp(BETA * R0) / BETA * sum(score)
        assert reference_update_direction(acts, THETA, "exact") == pytest.approx(causal, rel=1e-12)
        assert reference_update_direction(acts, THETA, "exact_whole") == pytest.approx(whole, rel=1e-12)
    assert round(expectation(lambda a, th: reference_update_direction(a, th, "exact")), 4) == 0.2162
    assert round(expectation(lambda a, th: reference_update_direction(a, th, "exact_whole")), 4) == 0.2162
    assert round(expectation(lambda a, th: reference_update_direction(a, th, "alg1")), 4) == 0.2661


def authors_update_direction(actions, theta, beta=BETA):
    """The change of theta when the reference's AuthorsReinforce updates on this episode with SGD, lr 1."""
    agent = ref.AuthorsReinforce(1, 2, hidden=1, beta=beta, gamma=1.0, lr_actor=1.0, seed=0)
    agent.actor = OneParameterPolicy(theta)
    agent.actor_opt = torch.optim.SGD(agent.actor.parameters(), lr=1.0)
    agent.update(np.zeros((len(actions), 1)), list(actions), [float(a) for a in actions])
    return float(agent.actor.theta.detach()[0]) - theta


def test_the_authors_reinforce_is_alg1_times_beta_squared_over_T_here():
    """Their weight beta e^{beta R_t} = beta^2 (1/beta) e^{beta R_t}, averaged over T = 2 steps, gamma = 1:
    on this example their expected update is Alg. 1's times beta^2 / 2, so the same biased direction."""
    for beta in (BETA, -0.5):
        alg1 = sum(probability(a, THETA) * alg1_direction(a, beta) for a in EPISODES)
        authors = sum(probability(a, THETA) * authors_update_direction(a, THETA, beta) for a in EPISODES)
        assert authors == pytest.approx(beta ** 2 * alg1 / 2, rel=1e-12)


def alg1_direction(actions, beta):
    agent = ref.RReinforce(1, 2, hidden=1, beta=beta, gamma=1.0, lr_actor=1.0, seed=0)
    agent.actor = OneParameterPolicy(THETA)
    agent.actor_opt = torch.optim.SGD(agent.actor.parameters(), lr=1.0)
    agent.update(np.zeros((len(actions), 1)), list(actions), [float(a) for a in actions])
    return float(agent.actor.theta.detach()[0]) - THETA


class TableCritic(torch.nn.Module):
    """V(s) = w . s without a bias: with one-hot states, V(s_i) = w_i."""

    def __init__(self, values):
        super().__init__()
        self.w = torch.nn.Parameter(torch.tensor(values, dtype=ref.DTYPE))

    def forward(self, states):
        return states @ self.w


def test_the_authors_baseline_update_by_hand():
    """r = [1, 1], gamma 0.5: R = [1.5, 1]; V(s_0), V(s_1) = 0.2, 0.3 and V(s_T) = 0.4 (the state after
    the last step), so A_t = R_t + gamma V(s_T) - V(s_t) = [1.5, 0.9]. With SGD at lr 1 the critic
    moves V(s_t) by -d mean(A^2)/dV(s_t) = +A_t and leaves V(s_T) alone (it is detached in the
    target); the actor moves by mean_t A_t d log pi(a_t)/d theta = (1.5 (1 - 1/2) + 0.9 (0 - 1/2)) / 2."""
    agent = ref.AuthorsReinforceBaseline(3, 2, hidden=1, beta=0.0, gamma=0.5, lr_actor=1.0, lr_critic=1.0, seed=0)
    agent.actor = OneParameterPolicy(0.0)
    agent.actor_opt = torch.optim.SGD(agent.actor.parameters(), lr=1.0)
    agent.critic = TableCritic([0.2, 0.3, 0.4])
    agent.critic_opt = torch.optim.SGD(agent.critic.parameters(), lr=1.0)
    agent.update(np.eye(3)[:2], [1, 0], [1.0, 1.0], final_state=np.eye(3)[2])
    np.testing.assert_allclose(agent.critic.w.detach().numpy(), [0.2 + 1.5, 0.3 + 0.9, 0.4], rtol=1e-12)
    assert float(agent.actor.theta.detach()[0]) == pytest.approx((1.5 * 0.5 + 0.9 * -0.5) / 2, rel=1e-12)
