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
  that gradient) gives 0.2162 in expectation. reference.py has no such weight form (it is item 4's
  `--weight-form exact`, not written yet), so this one is plain torch in the test.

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


def variant_direction(loss_fn, actions, theta, **kwargs):
    """-d loss / d theta of one of reinforce_variants' losses on this episode of the example."""
    th = torch.tensor(theta, dtype=torch.float64, requires_grad=True)
    log_probs = torch.stack([torch.nn.functional.logsigmoid(th if a == 1 else -th) for a in actions])
    rewards = torch.tensor([float(a) for a in actions], dtype=torch.float64)
    loss_fn(log_probs, rewards, beta=kwargs.pop("beta", BETA), gamma=1.0, **kwargs).backward()
    return -float(th.grad)


def test_the_variants_specification_gives_the_same_numbers():
    """reinforce_variants.py (the spec of --weight-form exact and --variant authors, not wired in yet)
    on the same example: its Alg. 1 is the reference's episode by episode, its exact forms have the
    expectation of the exact gradient, and the authors' loss is Alg. 1 times beta^2 / T here (their
    weight beta e^{beta R_t} = beta^2 (1/beta) e^{beta R_t}, averaged over T = 2 steps, gamma = 1)."""
    from rsrl_agent_node.algorithms import reinforce_variants as rv

    for acts in EPISODES:
        assert variant_direction(rv.alg1_loss, acts, THETA) == pytest.approx(
            reference_update_direction(acts, THETA), rel=1e-12)

    def expected(loss_fn, **kwargs):
        return sum(probability(acts, THETA) * variant_direction(loss_fn, acts, THETA, **kwargs) for acts in EPISODES)

    assert round(expected(rv.alg1_loss), 4) == 0.2661
    assert round(expected(rv.exact_loss, form="whole"), 4) == 0.2162
    assert round(expected(rv.exact_loss, form="causal"), 4) == 0.2162
    assert expected(rv.authors_loss) == pytest.approx(expected(rv.alg1_loss) / 2, rel=1e-12)
    assert expected(rv.authors_loss, beta=-0.5) == pytest.approx(0.25 * expected(rv.alg1_loss, beta=-0.5) / 2, rel=1e-12)
    with pytest.raises(ValueError, match="form"):
        expected(rv.exact_loss, form="other")


def test_the_authors_baseline_losses_by_hand():
    """r = [1, 1], gamma 0.5: R = [1.5, 1]; V(s_t) = [0.2, 0.3], V(state after the last step) = 0.4,
    so the advantage R_t + gamma V(s_T) - V(s_t) = [1.5, 0.9]; actor -mean(A log pi), critic mean(A^2)."""
    from rsrl_agent_node.algorithms import reinforce_variants as rv

    values = torch.tensor([0.2, 0.3], dtype=torch.float64, requires_grad=True)
    actor, critic = rv.authors_baseline_losses(torch.tensor([-0.1, -0.2], dtype=torch.float64),
                                               torch.tensor([1.0, 1.0], dtype=torch.float64), values,
                                               torch.tensor(0.4, dtype=torch.float64), gamma=0.5)
    assert float(actor) == pytest.approx(-(1.5 * -0.1 + 0.9 * -0.2) / 2)
    assert float(critic.detach()) == pytest.approx((1.5 ** 2 + 0.9 ** 2) / 2)
    critic.backward()
    np.testing.assert_allclose(values.grad.numpy(), [-1.5, -0.9])      # d mean(A^2)/dV = -A
