"""The batched core (agents.py) against the readable one-agent algorithms (reference.py), and the
authors' R-AC update and stop-learning rule against their published formulas. No ROS."""
import math

import numpy as np
import pytest
import torch

from rsrl_agent_node.algorithms import make_agents
from rsrl_agent_node.algorithms import reference as ref
from rsrl_agent_node.stop_rule import StopLearningRule

OBS, ACTIONS, HIDDEN = 4, 2, 8


def flat(net):
    """A reference nn.Sequential's parameters in the batched core's [W1, b1, W2, b2] layout."""
    return torch.cat([p.detach().reshape(-1) for p in (net[0].weight.t(), net[0].bias, net[2].weight.t(), net[2].bias)])


def drive(batched, reference, per_step: bool, steps: int = 60, reward: float = 1.0, seed: int = 0):
    """Feed both the same made-up transitions (actions chosen by the batched agent); episodes end by
    termination every 13 steps and by truncation every 29."""
    rng = np.random.default_rng(seed)
    s, t, episode = rng.normal(size=OBS), 0, ([], [], [])
    for i in range(steps):
        a = int(batched.act(s[None])[0])
        s1 = rng.normal(size=OBS)
        term, trunc = i % 13 == 12, i % 29 == 28 and i % 13 != 12
        batched.observe(np.array([reward]), s1[None], np.array([term]), np.array([trunc]))
        if per_step:
            reference.update(s, a, reward, s1, term, t)
        else:
            for buf, x in zip(episode, (s, a, reward)):
                buf.append(x)
            if term or trunc:
                reference.update(np.array(episode[0]), episode[1], episode[2])
                episode = ([], [], [])
        t = 0 if (term or trunc) else t + 1
        s = rng.normal(size=OBS) if (term or trunc) else s1


CASES = [
    ("r_reinforce", dict(beta=0.0), False),
    ("r_reinforce", dict(beta=-0.1), False),
    ("r_reinforce", dict(beta=0.1, weight_form="centred"), False),
    ("reinforce_baseline", dict(beta=0.0), False),
    ("r_ac", dict(beta=0.0), True),
    ("r_ac", dict(beta=-0.001), True),
    ("r_ac", dict(beta=-0.5), True),
    ("r_ac", dict(beta=0.1), True),
]
REFERENCE = {"r_reinforce": ref.RReinforce, "reinforce_baseline": ref.ReinforceBaseline, "r_ac": ref.RActorCritic}


@pytest.mark.parametrize("algorithm,extra,per_step", CASES, ids=lambda x: str(x))
def test_batched_core_equals_reference(algorithm, extra, per_step):
    common = dict(gamma=0.99, lr_actor=0.01, lr_critic=0.02, seed=3)
    batched = make_agents(algorithm, OBS, ACTIONS, HIDDEN, **common, **extra)
    reference = REFERENCE[algorithm](OBS, ACTIONS, HIDDEN, **common, **extra)
    before = flat(reference.actor)
    drive(batched, reference, per_step)
    # The core carries e^{beta v} and gamma^t as gradient units (Adam's eps is then measured in
    # that unit): equal to Adam on the literal gradient up to eps-sized terms.
    assert (flat(reference.actor) - before).abs().max() > 0.02            # learning happened
    assert torch.allclose(batched.actor.flat.detach()[0], flat(reference.actor), atol=1e-6, rtol=0)
    if batched.has_critic:
        assert torch.allclose(batched.critic.flat.detach()[0], flat(reference.critic), atol=1e-6, rtol=0)


@pytest.mark.parametrize("beta,reward_sign", [(0.0, 1.0), (-0.001, 1.0), (0.01, 1.0), (-0.01, -1.0), (0.05, -1.0)])
def test_authors_variant_batched_equals_reference_bit_for_bit(beta, reward_sign):
    common = dict(beta=beta, gamma=0.99, lr_actor=0.005, lr_critic=0.005, seed=1)
    batched = make_agents("r_ac", OBS, ACTIONS, HIDDEN, variant="authors", reward_sign=reward_sign, **common)
    reference = ref.AuthorsActorCritic(OBS, ACTIONS, HIDDEN, reward_sign=reward_sign, **common)
    drive(batched, reference, per_step=True, reward=reward_sign)
    assert torch.allclose(batched.actor.flat.detach()[0], flat(reference.actor), atol=1e-12, rtol=0)
    assert torch.allclose(batched.critic.flat.detach()[0], flat(reference.critic), atol=1e-12, rtol=0)


@pytest.mark.parametrize("beta,reward,reward_sign", [(-0.001, 1.0, 1.0), (0.005, 1.0, 1.0), (-0.01, -1.0, -1.0)])
def test_authors_update_on_a_hand_made_episode(beta, reward, reward_sign):
    """An episode s0 -> s1 -> s2 -> terminal, each transition given to a fresh agent. Adam's first
    step moves every parameter by lr against the sign of its gradient, so each output bias moves by
    +-lr in the direction the authors' formulas give, computed here from the critic's outputs:
        target = exp(beta r + gamma log(1e-15 + relu(Vbar(s'))))   (Vbar(s') := 0 at the terminal)
        critic loss (target - Vbar(s))^2       -> its output bias moves by lr sign(target - Vbar(s))
        actor  loss -w log pi(a|s), w = sign |beta| (target - Vbar(s))
               -> the taken action's logit bias moves by lr sign(w), the other one by -lr sign(w).
    (gamma^t scales a gradient, not the sign of Adam's first step; the bit-for-bit comparison with
    reference.AuthorsActorCritic above covers it.)
    """
    gamma, lr = 0.99, 1e-3
    states = [np.array([0.1, -0.2, 0.03, 0.4]), np.array([0.0, 0.5, -0.1, 0.2]),
              np.array([-0.3, 0.1, 0.2, -0.1]), np.array([0.2, 0.2, 0.2, 0.2])]
    sign = -1.0 if (reward_sign < 0 and beta < 0) else 1.0
    for t in range(3):
        agent = make_agents("r_ac", OBS, ACTIONS, HIDDEN, beta=beta, gamma=gamma, lr_actor=lr, lr_critic=lr,
                            seed=7 + t, variant="authors", reward_sign=reward_sign)
        s, s1, terminal = states[t], states[t + 1], t == 2
        with torch.no_grad():
            def V(x):
                return float(agent.critic(torch.tensor(x, dtype=torch.float64).reshape(1, 1, -1)).reshape(()))
            v_s, v_next = V(s), (0.0 if terminal else V(s1))
        target = math.exp(beta * reward + gamma * math.log(1e-15 + max(v_next, 0.0)))
        if terminal:   # log Vbar(terminal) = log 1e-15: the target is ~0, whatever Vbar(s') was
            assert target == pytest.approx(math.exp(beta * reward) * 1e-15 ** gamma)
        w = sign * abs(beta) * (target - v_s)
        actor_bias = agent.actor.unflatten(agent.actor.flat.detach())[3][0].clone()
        critic_bias = agent.critic.unflatten(agent.critic.flat.detach())[3][0].clone()
        a = int(agent.act(s[None])[0])
        agent.observe(np.array([reward]), s1[None], np.array([terminal]), np.array([False]))
        new_actor_bias = agent.actor.unflatten(agent.actor.flat.detach())[3][0]
        new_critic_bias = agent.critic.unflatten(agent.critic.flat.detach())[3][0]
        assert float(new_critic_bias - critic_bias) == pytest.approx(lr * np.sign(target - v_s), rel=1e-4)
        expected = np.where(np.arange(ACTIONS) == a, lr * np.sign(w), -lr * np.sign(w))
        # rel 1e-2: |w| is ~1e-5 for |beta| = 0.001, so Adam's eps shows in the 4th digit
        assert (new_actor_bias - actor_bias).numpy() == pytest.approx(expected, rel=1e-2)


def test_stop_rule_plateau_goal_and_never():
    plateau = StopLearningRule(1, cut_lr=0, return_range=200, goal=200)
    assert plateau.sensitivity == 4
    stopped_at = None
    for episode in range(1, 1001):
        if plateau.add(0, 100.0 + (episode % 3)):   # loop averages vary by < 4: a plateau
            stopped_at = episode
            break
    assert stopped_at == 610           # more than 3 x 20 = 60 loops of 10 episodes: at loop 61
    moving = StopLearningRule(1, cut_lr=0, return_range=200, goal=200)
    assert not any(moving.add(0, float(e % 200)) for e in range(2000))   # loop averages keep moving
    goal = StopLearningRule(1, cut_lr=1, return_range=200, goal=-100)
    stops = [e for e in range(1, 400) if goal.add(0, -80.0 if e % 2 else -120.0 + e / 10)]
    assert stops and stops[0] == 210   # more than 20 loops, the last 10 averages >= -100
    never = StopLearningRule(1, cut_lr=-1, return_range=200, goal=200)
    assert not any(never.add(0, 200.0) for _ in range(2000))


def test_stop_learning_freezes_only_the_chosen_agents():
    agents = make_agents("r_ac", OBS, ACTIONS, HIDDEN, beta=[0.0, -0.001], lr_actor=0.01, lr_critic=0.01, seed=[0, 1])
    agents.stop_learning(np.array([True, False]))
    before = agents.actor.flat.detach().clone(), agents.critic.flat.detach().clone()
    obs = np.random.default_rng(0).normal(size=(2, OBS))
    for _ in range(20):
        agents.act(obs)
        agents.observe(np.ones(2), obs, np.zeros(2, bool), np.zeros(2, bool))
    assert torch.equal(agents.actor.flat.detach()[0], before[0][0])
    assert torch.equal(agents.critic.flat.detach()[0], before[1][0])
    assert not torch.equal(agents.actor.flat.detach()[1], before[0][1])


def test_step_sizes_decay_with_episodes_and_stay_zero_when_frozen():
    agents = make_agents("r_ac", OBS, ACTIONS, HIDDEN, beta=0.0, lr_actor=[0.01, 0.01], lr_critic=[0.04, 0.04],
                         seed=[0, 1], lr_decay_episodes=4)
    obs = np.zeros((2, OBS))
    for episode in range(1, 9):
        agents.act(obs)
        agents.observe(np.ones(2), obs, np.ones(2, bool), np.zeros(2, bool))    # a 1-step episode
        if episode == 4:
            agents.stop_learning(np.array([False, True]))
        expected = 0.01 / (1 + episode / 4)
        assert agents.actor_opt.lr[0].item() == pytest.approx(expected)
        assert agents.critic_opt.lr[0].item() == pytest.approx(4 * expected)
        assert agents.actor_opt.lr[1].item() == (0.0 if episode >= 4 else pytest.approx(expected))
