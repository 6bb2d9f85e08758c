"""The batched core (agents.py) against the readable one-agent algorithms (reference.py), and the
authors' R-AC update and stop-learning rule against their published formulas. No ROS."""
import math

import numpy as np
import pytest
import torch

from rsrl_agent_node.algorithms import make_agents
from rsrl_agent_node.algorithms import reference as ref
from rsrl_agent_node.stop_rule import StopLearningRule

torch.set_num_threads(1)
OBS, ACTIONS, HIDDEN = 4, 2, 8


def flat(net):
    """A reference net's parameters in the batched core's [W1, b1, W2, b2] (+ log_std) layout."""
    if isinstance(net, ref.GaussianActor):
        return torch.cat([flat(net.mean), net.log_std.detach()])
    return torch.cat([p.detach().reshape(-1) for p in (net[0].weight.t(), net[0].bias, net[2].weight.t(), net[2].bias)])


def drive(batched, references, per_step: bool, updates: int = 50, reward_sign: float = 1.0, seed: int = 0):
    """Feed the batched agents and their one-agent references the same made-up transitions (actions
    chosen by the batched agents) until every agent has made `updates` updates. Agent k's episodes
    end every 3 + k % 7 steps, by truncation every third episode, so for K > 1 the episodic agents
    update at different steps (the other agents' rows are masked out of Adam)."""
    K = batched.K
    rng = np.random.default_rng(seed)
    s = rng.normal(size=(K, OBS))
    t = np.zeros(K, dtype=int)
    episodes = np.zeros(K, dtype=int)
    buffers = [([], [], []) for _ in range(K)]
    while int(batched.updates.min()) < updates:
        a = batched.act(s).numpy()
        if batched.continuous:   # the env gets the clipped action, the update the sample itself
            assert np.all(np.abs(a) <= 1.0)
            a = batched.last_action.numpy()
        s1 = rng.normal(size=(K, OBS))
        r = reward_sign * rng.uniform(0.0, 2.0, size=K)           # rewards of one sign, varied
        end = t + 1 == 3 + np.arange(K) % 7
        trunc = end & (episodes % 3 == 2)
        term = end & ~trunc
        batched.observe(r, s1, term, trunc)
        done_learning = batched.updates >= updates
        batched.stop_learning(done_learning)      # lr 0 from now on: these parameters stay as they are
        for k in range(K):
            if int(batched.updates[k]) > updates:
                continue        # agent k is done, and so is its reference
            if per_step:
                references[k].update(s[k], action_of(a, k), float(r[k]), s1[k], bool(term[k]), int(t[k]))
            else:
                for buf, x in zip(buffers[k], (s[k], action_of(a, k), float(r[k]))):
                    buf.append(x)
                if end[k]:
                    references[k].update(np.array(buffers[k][0]), buffers[k][1], buffers[k][2], final_state=s1[k])
                    buffers[k] = ([], [], [])
        t = np.where(end, 0, t + 1)
        episodes += end
        s = np.where(end[:, None], rng.normal(size=(K, OBS)), s1)


def action_of(actions, k):
    return actions[k] if actions.ndim > 1 else int(actions[k])


def max_relative_difference(batched_flat, reference_flat):
    """max_i |a_i - b_i| / max_i |b_i| for one agent's parameters."""
    return float((batched_flat - reference_flat).abs().max() / reference_flat.abs().max())


# (algorithm, options, per_step, betas for K = 64 drawn from, reward sign)
CASES = [
    ("r_reinforce", dict(weight_form="alg1"), False, (-0.5, -0.1, 0.0, 0.1, 0.5), 1.0),
    ("r_reinforce", dict(weight_form="centred"), False, (-0.5, -0.1, 0.0, 0.1, 0.5), 1.0),
    ("r_reinforce", dict(weight_form="alg1"), False, (-0.3, 0.0, 0.3), -1.0),
    ("r_reinforce", dict(weight_form="exact"), False, (-0.5, -0.1, 0.0, 0.1, 0.5), 1.0),
    ("r_reinforce", dict(weight_form="exact_whole"), False, (-0.5, -0.1, 0.0, 0.1, 0.5), 1.0),
    ("r_reinforce", dict(weight_form="exact"), False, (-0.3, 0.0, 0.3), -1.0),
    ("r_reinforce", dict(variant="authors"), False, (-0.5, -0.1, 0.0, 0.1, 0.5), 1.0),
    ("r_reinforce", dict(variant="authors"), False, (-0.3, 0.0, 0.3), -1.0),
    ("reinforce_baseline", dict(), False, (0.0,), 1.0),
    ("reinforce_baseline", dict(variant="authors"), False, (0.0,), 1.0),
    ("r_ac", dict(), True, (-0.5, -0.01, 0.0, 0.01, 0.1, 0.5), 1.0),
    ("r_ac", dict(), True, (-0.1, 0.0, 0.05), -1.0),
    ("r_ac", dict(variant="authors", reward_sign=1.0), True, (-0.01, 0.0, 0.01, 0.05), 1.0),
    ("r_ac", dict(variant="authors", reward_sign=-1.0), True, (-0.01, 0.0, 0.05), -1.0),
]


REFERENCE = {"r_reinforce": ref.RReinforce, "reinforce_baseline": ref.ReinforceBaseline, "r_ac": ref.RActorCritic}


def _reference_for(algorithm, options, num_actions=ACTIONS, **common):
    no_critic = {k: v for k, v in common.items() if k != "lr_critic"}
    if options.get("variant") == "authors":
        if algorithm == "r_reinforce":
            return ref.AuthorsReinforce(OBS, num_actions, HIDDEN, **no_critic)
        if algorithm == "reinforce_baseline":
            return ref.AuthorsReinforceBaseline(OBS, num_actions, HIDDEN, **common)
        return ref.AuthorsActorCritic(OBS, num_actions, HIDDEN, reward_sign=options["reward_sign"], **common)
    if algorithm == "r_reinforce":
        return ref.RReinforce(OBS, num_actions, HIDDEN, weight_form=options["weight_form"],
                              **{k: v for k, v in common.items() if k != "lr_critic"})
    return REFERENCE[algorithm](OBS, num_actions, HIDDEN, **common)


@pytest.mark.parametrize("K", [1, 64])
@pytest.mark.parametrize("algorithm,options,per_step,betas,reward_sign", CASES, ids=lambda x: str(x))
def test_batched_core_equals_reference_after_50_updates(algorithm, options, per_step, betas, reward_sign, K):
    """Every agent of the batch ends 50 updates (float64) within 1e-9 relative of its own
    reference.py agent: same seed, beta and learning rates, fed the same transitions. K = 64 mixes
    seeds, betas and lrs (and, for the episodic algorithms, episode ends at different steps)."""
    _compare_with_reference(algorithm, options, per_step, betas, reward_sign, K)


# a continuous action space of 2 dimensions in [-1, 1]: sigma starts at 1, so many samples are
# clipped for the env, and the update must use the sample itself
GAUSSIAN = dict(action_low=[-1.0, -1.0], action_high=[1.0, 1.0])
GAUSSIAN_CASES = [case for case in CASES if case[4] > 0]


@pytest.mark.parametrize("K", [1, 64])
@pytest.mark.parametrize("algorithm,options,per_step,betas,reward_sign", GAUSSIAN_CASES, ids=lambda x: str(x))
def test_gaussian_policy_core_equals_reference_after_50_updates(algorithm, options, per_step, betas, reward_sign, K):
    """The same agreement for a Gaussian policy (mean network + learnt log std) on 2-dimensional
    continuous actions: every algorithm, both R-AC variants, K = 1 and 64."""
    _compare_with_reference(algorithm, options, per_step, betas, reward_sign, K, continuous=True)


def _compare_with_reference(algorithm, options, per_step, betas, reward_sign, K, continuous=False):
    gen = np.random.default_rng(K)
    beta = [float(betas[k % len(betas)]) for k in range(K)] if K > 1 else [float(betas[-1])]
    seed = [int(x) for x in gen.integers(0, 10_000, size=K)]
    lr_actor = [float(x) for x in gen.uniform(0.002, 0.02, size=K)]
    lr_critic = [float(x) for x in gen.uniform(0.002, 0.02, size=K)]
    with_critic = algorithm != "r_reinforce"
    space = GAUSSIAN if continuous else {}
    batched = make_agents(algorithm, OBS, 0 if continuous else ACTIONS, HIDDEN, beta=beta, gamma=0.99,
                          lr_actor=lr_actor, seed=seed, **({"lr_critic": lr_critic} if with_critic else {}),
                          **options, **space)
    dims = {"num_actions": 0, "action_dim": 2} if continuous else {}
    references = [_reference_for(algorithm, options, beta=beta[k], gamma=0.99, lr_actor=lr_actor[k],
                                 lr_critic=lr_critic[k], seed=seed[k], **dims) for k in range(K)]
    before = [flat(r.actor) for r in references]
    drive(batched, references, per_step, reward_sign=reward_sign)
    worst = 0.0
    for k in range(K):
        assert (flat(references[k].actor) - before[k]).abs().max() > 0.01          # learning happened
        if continuous:   # and sigma was learnt too
            assert (references[k].actor.log_std.detach() - ref.LOG_STD_INIT).abs().max() > 1e-5
        nets = [("actor", batched.actor, references[k].actor)]
        if with_critic:
            nets.append(("critic", batched.critic, references[k].critic))
        for name, net, reference_net in nets:
            difference = max_relative_difference(net.flat.detach()[k], flat(reference_net))
            worst = max(worst, difference)
            assert difference < 1e-9, (k, name, beta[k], difference)
    print(f"largest relative difference over {K} agents: {worst:.1e}")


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
