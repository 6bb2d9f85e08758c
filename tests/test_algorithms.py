"""Unit tests of the algorithms core (no ROS): the maths against Alg. 1 / Alg. 2 written out
independently with plain autograd, limits in beta, signs, critic fixed point, batching, Adam,
sampling and checkpoints. Extreme |beta R|: test_log_domain.py; against reference.py over 50
updates: test_reference.py."""
import copy
import math

import gymnasium as gym
import numpy as np
import pytest
import torch
from torch import nn

from rsrl_agent_node.algorithms import BatchedAdam, CheckpointError, latest_checkpoint, load, make_agents, phi, save
from rsrl_agent_node.algorithms import checkpoint as ckpt_mod

torch.set_num_threads(1)
D, A, H = 3, 2, 8


# ----------------------------------------------------------------------------- helpers
class Net(nn.Module):
    """A separate nn.Module copy of agent k's batched MLP (the 'independent' computation)."""

    def __init__(self, params, k):
        super().__init__()
        w1, b1, w2, b2 = [p.detach()[k] for p in params]
        self.l1 = nn.Linear(w1.shape[0], w1.shape[1]).double()
        self.l2 = nn.Linear(w2.shape[0], w2.shape[1]).double()
        with torch.no_grad():
            self.l1.weight.copy_(w1.t()); self.l1.bias.copy_(b1)
            self.l2.weight.copy_(w2.t()); self.l2.bias.copy_(b2)

    def forward(self, x):
        return self.l2(torch.relu(self.l1(x)))

    def grads_like_agent(self, loss):
        """Gradient of loss in the agent's layout (W as [in, out])."""
        g1w, g1b, g2w, g2b = torch.autograd.grad(loss, [self.l1.weight, self.l1.bias, self.l2.weight, self.l2.bias])
        return [g1w.t(), g1b, g2w.t(), g2b]


def critic_lr(algorithm, lr):
    """{"lr_critic": lr} for the algorithms with a critic (the others refuse the parameter)."""
    return {"lr_critic": lr} if algorithm != "r_reinforce" else {}


def flat(gs):
    return torch.cat([g.reshape(-1) for g in gs])


def agent_ascent(agents, net, k=0):
    """Ascent direction of agent k's last update: -(loss gradient)."""
    return [-g[k] for g in agents.last_grads[net]]


EP_OBS = torch.tensor([[0.1, -0.2, 0.3], [0.5, 0.1, -0.4], [-0.3, 0.8, 0.2], [0.2, 0.2, -0.9]], dtype=torch.float64)
EP_REW = [1.0, -0.5, 2.0, 0.3]


def play_episode(agents, obs=EP_OBS, rew=EP_REW, truncate=False, after_step=None):
    """Drive the online interface through one hand-made episode; returns the sampled actions."""
    acts = []
    T = len(rew)
    for t in range(T):
        a = agents.act(obs[t].unsqueeze(0).expand(agents.K, -1))
        acts.append(int(a[0]))
        nxt = obs[t + 1] if t + 1 < T else -obs[0]
        last = t == T - 1
        agents.observe(torch.full((agents.K,), rew[t], dtype=torch.float64), nxt.unsqueeze(0).expand(agents.K, -1),
                       torch.full((agents.K,), last and not truncate), torch.full((agents.K,), last and truncate))
        if after_step is not None:
            after_step(t)
    return acts


# ----------------------------------------------------------------------------- phi
def test_phi_exact_zero_branch_continuity_and_sign():
    x = torch.linspace(-5, 5, 11, dtype=torch.float64)
    assert torch.equal(phi(x, torch.zeros_like(x)), x)            # beta == 0 chosen exactly
    assert torch.allclose(phi(x, torch.full_like(x, 1e-9)), x, atol=1e-7)
    for b in (-2.0, -0.1, 0.1, 2.0):
        y = phi(x, torch.full_like(x, b))
        assert torch.equal(torch.sign(y), torch.sign(x))
    mixed = phi(torch.tensor([2.0, 2.0], dtype=torch.float64), torch.tensor([0.0, 0.5], dtype=torch.float64))
    assert mixed[0] == 2.0 and abs(mixed[1] - math.expm1(1.0) / 0.5) < 1e-12


# ----------------------------------------------------------------------------- Adam
def test_batched_adam_equals_torch_adam_and_respects_mask():
    torch.manual_seed(0)
    p = torch.randn(1, 4, 3, dtype=torch.float64)
    ref = nn.Parameter(p[0].clone())
    ours = [p.clone()]
    opt_ref = torch.optim.Adam([ref], lr=0.01)
    opt = BatchedAdam(ours, torch.tensor([0.01], dtype=torch.float64))
    for _ in range(6):
        g = torch.randn(4, 3, dtype=torch.float64)
        ref.grad = g.clone(); opt_ref.step()
        opt.step([g.unsqueeze(0)])
        assert torch.allclose(ours[0][0], ref.detach(), rtol=0, atol=1e-12)
    # mask: agent 1 never moves and keeps zero moments / step count
    q = [torch.zeros(2, 3, dtype=torch.float64)]
    opt2 = BatchedAdam(q, torch.tensor([0.1, 0.1]))
    opt2.step([torch.ones(2, 3, dtype=torch.float64)], mask=torch.tensor([True, False]))
    assert torch.all(q[0][0] != 0) and torch.all(q[0][1] == 0)
    assert opt2.step_count.tolist() == [1, 0] and torch.all(opt2.m[0][1] == 0)


# ----------------------------------------------------------------------------- Alg. 1 literal
def literal_alg1_ascent(net, obs, acts, rew, beta, gamma, centred=False):
    """Alg. 1 summed over t; centred: minus the constant-baseline term (1/beta) sum_t gamma^t grad log pi."""
    T = len(rew)
    logp = torch.log_softmax(net(obs[:T]), -1)[torch.arange(T), torch.tensor(acts)]
    total = 0.0
    for t in range(T):
        R = sum(gamma ** (tp - t) * rew[tp] for tp in range(t, T))
        if beta == 0:
            total = total + gamma ** t * R * logp[t]                                  # plain REINFORCE
        else:
            total = total + gamma ** t * (1 / beta) * math.exp(beta * R) * logp[t]    # Alg. 1
            if centred:
                total = total - (1 / beta) * gamma ** t * logp[t]                    # removed constant
    return net.grads_like_agent(total)


@pytest.mark.parametrize("weight_form", ["alg1", "centred"])
@pytest.mark.parametrize("beta", [0.7, -0.7, 0.0])
def test_r_reinforce_gradient_matches_alg1(beta, weight_form):
    ag = make_agents("r_reinforce", D, A, H, beta=beta, gamma=0.9, lr_actor=0.0, seed=3,
                     weight_form=weight_form)
    net = Net(ag.actor.params, 0)
    acts = play_episode(ag)
    assert ag.updates_done.tolist() == [1]
    ours = agent_ascent(ag, "actor")
    ref = literal_alg1_ascent(net, EP_OBS, acts, EP_REW, beta, 0.9, centred=weight_form == "centred")
    for o, r in zip(ours, ref):
        assert torch.allclose(o, r, rtol=1e-9, atol=1e-12)


def test_alg1_and_centred_differ_by_the_constant_baseline_only():
    """Same episode, same weights: the two forms' gradients differ by exactly
    (1/beta) sum_t gamma^t grad log pi, whose expectation over the actions is zero."""
    grads = {}
    for form in ("alg1", "centred"):
        ag = make_agents("r_reinforce", D, A, H, beta=-0.7, gamma=0.9, lr_actor=0.0, seed=3, weight_form=form)
        net = Net(ag.actor.params, 0)
        acts = play_episode(ag)
        grads[form] = agent_ascent(ag, "actor")
    T = len(EP_REW)
    logp = torch.log_softmax(net(EP_OBS[:T]), -1)[torch.arange(T), torch.tensor(acts)]
    constant = net.grads_like_agent(sum((1 / -0.7) * 0.9 ** t * logp[t] for t in range(T)))
    for a, c, k in zip(grads["alg1"], grads["centred"], constant):
        assert torch.allclose(a - c, k, rtol=1e-9, atol=1e-12)
    assert flat(constant).abs().max() > 1e-3  # a real difference on one sample
    # ... but zero in expectation: sum_a pi(a|s) grad log pi(a|s) = 0 for any s.
    s = EP_OBS[:1]
    p = torch.softmax(net(s), -1)[0]
    expected = sum(p[a].item() * flat(net.grads_like_agent(torch.log_softmax(net(s), -1)[0, a])) for a in range(A))
    assert expected.abs().max() < 1e-12


def test_reinforce_baseline_matches_written_out_update():
    ag = make_agents("reinforce_baseline", D, A, H, beta=0.0, gamma=0.9, lr_actor=0.0, lr_critic=0.0, seed=4)
    pi, V = Net(ag.actor.params, 0), Net(ag.critic.params, 0)
    acts = play_episode(ag)
    T = len(EP_REW)
    R = torch.tensor([sum(0.9 ** (tp - t) * EP_REW[tp] for tp in range(t, T)) for t in range(T)], dtype=torch.float64)
    v = V(EP_OBS).squeeze(-1)
    logp = torch.log_softmax(pi(EP_OBS), -1)[torch.arange(T), torch.tensor(acts)]
    actor_ref = pi.grads_like_agent(sum(0.9 ** t * (R[t] - v[t].detach()) * logp[t] for t in range(T)))
    critic_ref = V.grads_like_agent(-((v - R) ** 2).mean())    # ascent on -MSE
    for o, r in zip(agent_ascent(ag, "actor"), actor_ref):
        assert torch.allclose(o, r, rtol=1e-9, atol=1e-12)
    for o, r in zip(agent_ascent(ag, "critic"), critic_ref):
        assert torch.allclose(o, r, rtol=1e-9, atol=1e-12)


def test_reinforce_baseline_rejects_nonzero_beta():
    with pytest.raises(ValueError, match="beta must be 0"):
        make_agents("reinforce_baseline", D, A, H, beta=[0.0, 0.1])


# ----------------------------------------------------------------------------- Alg. 2 literal
def literal_alg2_step(pi, V, s, a, r, s1, terminal, t, beta, gamma):
    """One step of Alg. 2 with 1/beta (not 1/|beta|), critic divided by beta^2; OAC at beta = 0."""
    logp = torch.log_softmax(pi(s), -1)[a]
    v_s = V(s).squeeze(-1)
    if beta == 0:
        target = r + (0.0 if terminal else gamma * V(s1).squeeze(-1).detach())
        delta = (target - v_s).detach()
        return pi.grads_like_agent(gamma ** t * delta * logp), V.grads_like_agent(gamma ** t * delta * v_s)
    Vbar_s = torch.exp(beta * v_s)
    log_Vbar_next = 0.0 if terminal else torch.log(torch.exp(beta * V(s1).squeeze(-1))).detach()
    R_hat = beta * r + gamma * log_Vbar_next
    err = (torch.exp(torch.as_tensor(R_hat, dtype=torch.float64)) - Vbar_s).detach()
    actor = pi.grads_like_agent(gamma ** t * (1 / beta) * err * logp)
    critic = V.grads_like_agent(gamma ** t * err * Vbar_s / beta ** 2)   # (e^R - Vbar) grad Vbar / beta^2
    return actor, critic


@pytest.mark.parametrize("beta,truncate", [(0.6, False), (-0.6, False), (0.0, False), (-0.6, True), (0.6, True)])
def test_r_ac_gradients_match_alg2(beta, truncate):
    ag = make_agents("r_ac", D, A, H, beta=beta, gamma=0.9, lr_actor=0.0, lr_critic=0.0, seed=5)
    pi, V = Net(ag.actor.params, 0), Net(ag.critic.params, 0)
    seen = []
    play_episode(ag, truncate=truncate, after_step=lambda t: seen.append(
        (agent_ascent(ag, "actor"), agent_ascent(ag, "critic"), int(ag.last_action[0]))))
    T = len(EP_REW)
    for t in range(T):
        s1 = EP_OBS[t + 1] if t + 1 < T else -EP_OBS[0]
        ref_a, ref_c = literal_alg2_step(pi, V, EP_OBS[t], seen[t][2], EP_REW[t], s1,
                                         terminal=(t == T - 1 and not truncate), t=t, beta=beta, gamma=0.9)
        for o, r in zip(seen[t][0], ref_a):
            assert torch.allclose(o, r, rtol=1e-9, atol=1e-12)
        for o, r in zip(seen[t][1], ref_c):
            assert torch.allclose(o, r, rtol=1e-9, atol=1e-12)


# ----------------------------------------------------------------------------- beta -> 0
def _cos(a, b):
    a, b = flat(a), flat(b)
    return float(a @ b / (a.norm() * b.norm()))


@pytest.mark.parametrize("algorithm", ["r_reinforce", "r_ac"])
def test_tiny_beta_matches_beta_zero_direction(algorithm):
    """The centred R-REINFORCE form and R-AC are continuous at beta = 0 (Alg. 1's literal form
    is not: its constant 1/beta dominates, see test_alg1_form_is_not_continuous_at_zero)."""
    grads = {}
    extra = {"weight_form": "centred"} if algorithm == "r_reinforce" else {}
    for beta in (0.0, 1e-6, -1e-6):
        ag = make_agents(algorithm, D, A, H, beta=beta, gamma=0.9, lr_actor=0.0, seed=6, **critic_lr(algorithm, 0.0),
                         **extra)
        got = []
        play_episode(ag, after_step=lambda t: got.append(agent_ascent(ag, "actor")) if ag.last_grads else None)
        grads[beta] = got[-1] if algorithm == "r_reinforce" else [sum(g) for g in zip(*got)]
    for beta in (1e-6, -1e-6):
        assert _cos(grads[beta], grads[0.0]) > 0.999


def test_alg1_form_is_not_continuous_at_zero():
    """Why "centred" exists: with the literal weight (1/beta) e^{beta R}, beta = 1e-6 gives a
    gradient dominated by the 1e6 sum_t gamma^t grad log pi term, not REINFORCE's direction."""
    grads = {}
    for beta in (0.0, 1e-6):
        ag = make_agents("r_reinforce", D, A, H, beta=beta, gamma=0.9, lr_actor=0.0, seed=6, weight_form="alg1")
        play_episode(ag)
        grads[beta] = agent_ascent(ag, "actor")
    assert _cos(grads[1e-6], grads[0.0]) < 0.99


# ----------------------------------------------------------------------------- signs
@pytest.mark.parametrize("algorithm", ["r_reinforce", "r_ac"])
def test_every_beta_sign_moves_toward_the_better_arm(algorithm):
    """2-armed bandit (one-step episodes): arm 0 pays 1, arm 1 pays 0. For beta < 0, = 0, > 0
    the probability of arm 0 must grow (with the printed 1/|beta| the beta < 0 agent would
    move toward arm 1)."""
    betas = [-1.0, 0.0, 1.0]
    ag = make_agents(algorithm, 1, 2, 8, beta=betas, gamma=0.99, lr_actor=0.01, seed=[7, 7, 7],
                     **critic_lr(algorithm, 0.01))
    one = torch.ones(3, 1, dtype=torch.float64)
    p0 = ag.probs(one)[:, 0].clone()
    for _ in range(300):
        a = ag.act(one)
        ag.observe((a == 0).to(torch.float64), one, torch.ones(3, dtype=torch.bool), torch.zeros(3, dtype=torch.bool))
    p1 = ag.probs(one)[:, 0]
    assert torch.all(p1 > p0 + 0.2), (p0, p1)


# ----------------------------------------------------------------------------- critic fixed point
def test_r_ac_critic_converges_to_exact_exponential_value():
    """Fixed policy (alpha = 0) on a 2-step episodic MDP with gamma = 1, where the paper's
    multiplicative Bellman equation Vbar(s) = E[e^{beta r} Vbar(s')] is exact (no epsilon(gamma)).
    s0 -a-> s1 with r = 0 or 2; s1 -a-> terminal with r = 1 or -1. Exact:
    E[e^{beta R} | s0] = (sum_a pi(a|s0) e^{beta r0(a)}) (sum_a pi(a|s1) e^{beta r1(a)})."""
    betas = [-0.5, 0.5]
    ag = make_agents("r_ac", 2, 2, 16, beta=betas, gamma=1.0, lr_actor=0.0, lr_critic=0.003, seed=[11, 12])
    s0 = torch.tensor([[1.0, 0.0]] * 2, dtype=torch.float64)
    s1 = torch.tensor([[0.0, 1.0]] * 2, dtype=torch.float64)
    r0, r1 = torch.tensor([0.0, 2.0]), torch.tensor([1.0, -1.0])
    no, yes = torch.zeros(2, dtype=torch.bool), torch.ones(2, dtype=torch.bool)
    est = []
    for ep in range(2500):
        a = ag.act(s0); ag.observe(r0[a], s1, no, no)
        a = ag.act(s1); ag.observe(r1[a], s1, yes, no)
        if ep >= 2000:
            with torch.no_grad():
                est.append(torch.exp(torch.tensor(betas, dtype=torch.float64) * ag.critic(s0).squeeze(-1)))
    Vbar_est = torch.stack(est).mean(0)
    p0, p1 = ag.probs(s0), ag.probs(s1)
    b = torch.tensor(betas, dtype=torch.float64)
    exact = (p0 * torch.exp(b[:, None] * r0.double())).sum(1) * (p1 * torch.exp(b[:, None] * r1.double())).sum(1)
    assert torch.all((Vbar_est / exact - 1).abs() < 0.05), (Vbar_est, exact)


# ----------------------------------------------------------------------------- batching
def _run_cartpole(ag, seeds, steps):
    envs = [gym.make("CartPole-v1", max_episode_steps=200) for _ in seeds]
    obs = np.stack([e.reset(seed=int(s))[0] for e, s in zip(envs, seeds)])
    for _ in range(steps):
        a = ag.act(obs).numpy()
        out = [e.step(int(x)) for e, x in zip(envs, a)]
        nxt = np.stack([o[0] for o in out])
        ag.observe(np.array([o[1] for o in out]), nxt, np.array([o[2] for o in out]), np.array([o[3] for o in out]))
        obs = nxt.copy()
        for k, o in enumerate(out):
            if o[2] or o[3]:
                obs[k] = envs[k].reset()[0]
    return ag


@pytest.mark.parametrize("algorithm,betas,steps", [("r_reinforce", [-0.1, 0.0, 0.1], 250),
                                                   ("r_ac", [-0.001, 0.0, 0.01], 200)])
def test_batched_equals_separate_runs(algorithm, betas, steps):
    seeds, lra, lrc = [21, 22, 23], [0.01, 0.005, 0.007], [0.001, 0.002, 0.003]
    big = _run_cartpole(make_agents(algorithm, 4, 2, 16, beta=betas, lr_actor=lra, seed=seeds, **critic_lr(algorithm, lrc)),
                        seeds, steps)
    assert big.episodes_completed.min() >= 5 and big.updates_done.min() >= 5
    for k in range(3):
        one = _run_cartpole(make_agents(algorithm, 4, 2, 16, beta=betas[k], lr_actor=lra[k], seed=seeds[k],
                                        **critic_lr(algorithm, lrc[k])), [seeds[k]], steps)
        assert one.episodes_completed[0] == big.episodes_completed[k]
        nets = [(big.actor, one.actor)] + ([(big.critic, one.critic)] if big.has_critic else [])
        for nb, n1 in nets:
            for pb, p1 in zip(nb.params, n1.params):
                assert torch.allclose(pb[k], p1[0], rtol=0, atol=1e-5)


def test_init_and_sampling_do_not_depend_on_K():
    big = make_agents("r_ac", D, A, H, seed=[5, 9, 5])
    one = make_agents("r_ac", D, A, H, seed=9)
    for pb, p1 in zip(big.actor.params + big.critic.params, one.actor.params + one.critic.params):
        assert torch.equal(pb[1], p1[0]) and torch.equal(pb[0], pb[2])
    ref = nn.Linear(D, H).double()  # nn.Linear default init drawn from seed 9's generator
    g = torch.Generator().manual_seed(9)
    nn.init.kaiming_uniform_(ref.weight, a=math.sqrt(5), generator=g)
    assert torch.equal(ref.weight.t(), one.actor.params[0][0])
    obs = torch.zeros(3, D, dtype=torch.float64)
    ab = torch.stack([big.act(obs) for _ in range(50)])
    a1 = torch.stack([one.act(obs[:1]) for _ in range(50)])
    assert torch.equal(ab[:, 1], a1[:, 0]) and torch.equal(ab[:, 0], ab[:, 2])
    assert 10 < int(ab[:, 1].sum()) < 40  # both actions appear


# ----------------------------------------------------------------------------- episode control
def test_abandon_episode_drops_partial_episode_and_eval_mode_freezes():
    ag = make_agents("r_reinforce", D, A, H, beta=0.5, gamma=0.9, lr_actor=0.0, seed=13)
    net = Net(ag.actor.params, 0)
    for t in range(2):  # a partial episode, then the step stream breaks
        ag.act(EP_OBS[t:t + 1]); ag.observe([5.0], EP_OBS[t + 1:t + 2], [False], [False])
    ag.abandon_episode([True])
    assert ag.t.tolist() == [0] and ag.updates_done.tolist() == [0]
    acts = play_episode(ag)
    ref = literal_alg1_ascent(net, EP_OBS, acts, EP_REW, 0.5, 0.9)   # only the complete episode
    for o, r in zip(agent_ascent(ag, "actor"), ref):
        assert torch.allclose(o, r, rtol=1e-9, atol=1e-12)
    # eval mode: no learning, greedy = argmax
    ag2 = make_agents("r_ac", D, A, H, beta=0.1, lr_actor=0.1, lr_critic=0.1, seed=14)
    before = [p.detach().clone() for p in ag2.actor.params + ag2.critic.params]
    ag2.train = False
    ag2.greedy = True
    play_episode(ag2)
    assert ag2.updates_done.tolist() == [0] and ag2.episodes_completed.tolist() == [1]
    assert all(torch.equal(p, q) for p, q in zip(before, ag2.actor.params + ag2.critic.params))
    assert int(ag2.act(EP_OBS[:1])[0]) == int(ag2.probs(EP_OBS[:1]).argmax())
    with pytest.raises(RuntimeError):
        ag3 = make_agents("r_ac", D, A, H)
        ag3.observe([0.0], EP_OBS[:1], [False], [False])


# ----------------------------------------------------------------------------- checkpoints
@pytest.mark.parametrize("algorithm,options", [("r_reinforce", {}), ("r_ac", {}), ("reinforce_baseline", {}),
                                               ("r_reinforce", {"weight_form": "exact"}),
                                               ("r_reinforce", {"variant": "authors"}),
                                               ("reinforce_baseline", {"variant": "authors"})], ids=str)
def test_checkpoint_roundtrip_continues_bit_identically(tmp_path, algorithm, options):
    betas = [-0.1, 0.0] if algorithm != "reinforce_baseline" else [0.0, 0.0]
    ag = make_agents(algorithm, 4, 2, 16, beta=betas, lr_actor=0.01, seed=[31, 32], **critic_lr(algorithm, 0.003),
                     **options)
    envs = [gym.make("CartPole-v1", max_episode_steps=200) for _ in range(2)]
    obs = np.stack([e.reset(seed=s)[0] for e, s in zip(envs, (31, 32))])

    def run(agents, envs, obs, n):
        for _ in range(n):
            a = agents.act(obs).numpy()
            out = [e.step(int(x)) for e, x in zip(envs, a)]
            nxt = np.stack([o[0] for o in out])
            agents.observe(np.array([o[1] for o in out]), nxt, np.array([o[2] for o in out]),
                           np.array([o[3] for o in out]))
            obs = nxt.copy()
            for k, o in enumerate(out):
                if o[2] or o[3]:
                    obs[k] = envs[k].reset()[0]
        return obs

    obs = run(ag, envs, obs, 77)                  # stop mid-episode on purpose
    path = save(ag, tmp_path / "a.pt")
    envs_b, obs_b = copy.deepcopy(envs), obs.copy()
    obs = run(ag, envs, obs, 150)
    ag_b = load(path)
    obs_b = run(ag_b, envs_b, obs_b, 150)
    assert np.array_equal(obs, obs_b)
    nets = ag.actor.params + (ag.critic.params if ag.has_critic else [])
    nets_b = ag_b.actor.params + (ag_b.critic.params if ag_b.has_critic else [])
    assert all(torch.equal(p, q) for p, q in zip(nets, nets_b))
    assert torch.equal(ag.rng_counter, ag_b.rng_counter) and torch.equal(ag.updates_done, ag_b.updates_done)
    assert torch.equal(ag.actor_opt.m[0], ag_b.actor_opt.m[0])
    assert type(ag_b) is type(ag) and ag_b.hyperparameters() == ag.hyperparameters()


def test_checkpoint_corrupt_truncated_and_weights_only(tmp_path, monkeypatch):
    ag = make_agents("r_ac", 4, 2, 16, beta=0.01, seed=1)
    p = save(ag, tmp_path / "ok.pt")
    data = p.read_bytes()
    (tmp_path / "trunc.pt").write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="truncated or corrupt"):
        load(tmp_path / "trunc.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError):
        load(tmp_path / "junk.pt")
    torch.save({"x": torch.zeros(1)}, tmp_path / "foreign.pt")
    with pytest.raises(CheckpointError, match="not an rsrl agents checkpoint"):
        load(tmp_path / "foreign.pt")
    with pytest.raises(CheckpointError, match="does not exist"):
        load(tmp_path / "missing.pt")
    # a pickled object (code) is refused because loading is weights_only
    torch.save({"format": "rsrl-agents-v1", "obj": Net(ag.actor.params, 0)}, tmp_path / "code.pt")
    with pytest.raises(CheckpointError):
        load(tmp_path / "code.pt")
    seen = {}
    real = torch.load
    monkeypatch.setattr(ckpt_mod.torch, "load", lambda *a, **kw: (seen.update(kw), real(*a, **kw))[1])
    load(p)
    assert seen.get("weights_only") is True
    assert not list(tmp_path.glob("*.tmp"))
    import os
    import time
    later = save(ag, tmp_path / "later.pt")
    os.utime(later, ns=(time.time_ns() + 10**9, time.time_ns() + 10**9))
    assert latest_checkpoint(tmp_path) == later
    assert latest_checkpoint(tmp_path / "nope") is None
