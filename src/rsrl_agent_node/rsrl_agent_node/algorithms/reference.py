r"""The paper's algorithms for ONE agent, written with autograd as the paper states them.

Read this file first: it is the specification. The batched core (agents.py) computes the same
updates for K agents at once (the same losses, one backward over the K agents, a batched Adam),
and tests/test_reference.py checks it against this file: 1e-9 relative after 50 updates.
Where |beta R| is so large that these literal formulas overflow or lose the update, the core
works in the log domain (docs/maths.md); this file does not.

Notation as in the paper (Noorani, Mavridis, Baras, "Risk-Sensitive RL with Exponential Criteria"):
    R_t = sum_{t' >= t} gamma^{t'-t} r_{t'}           reward-to-go
    beta                                               risk parameter (< 0 averse, 0 neutral, > 0 seeking)
    alpha, alpha_bar                                   actor and critic step sizes (Adam's lr here)
    Vbar(s) = E[exp(beta R_t) | s_t = s]               the critic of R-AC

Where this file departs from the printed text, it says so at the line (three places, all in
Alg. 2): the actor's 1/beta instead of 1/|beta|, the critic's constant beta^2 dropped, and the
critic parametrised positive as Vbar = exp(beta v). `AuthorsReinforce`, `AuthorsReinforceBaseline`
and `AuthorsActorCritic` are the updates of the authors' released code instead (variant "authors"),
written from their description, for comparison. RReinforce's weight forms "exact" and
"exact_whole" are the unbiased gradient of Alg. 1's objective (an ablation; weights.py says why).

Everything is float64; networks are in -> hidden (ReLU) -> out, initialised like nn.Linear from a
torch.Generator seeded with `seed` (actor first, then critic), exactly as the batched core does.

Actions: discrete (pi = softmax of the actor's output, num_actions of them), or continuous when
`action_dim` > 0: pi(a|s) = N(mu(s), diag(sigma^2)) with the actor's output as the mean and a
learnt state-independent log sigma (GaussianActor). The updates are the same formulas with that
log pi; the batched core's action is the unclipped sample (distributions.py).
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import torch
from torch import nn

from .distributions import LOG_STD_INIT

DTYPE = torch.float64


def make_mlp(in_size: int, hidden: int, out_size: int, generator: torch.Generator) -> nn.Sequential:
    """in -> hidden (ReLU) -> out, with nn.Linear's default initialisation drawn from `generator`."""
    layers = [nn.Linear(in_size, hidden, dtype=DTYPE), nn.Linear(hidden, out_size, dtype=DTYPE)]
    with torch.no_grad():
        for layer in layers:
            nn.init.kaiming_uniform_(layer.weight, a=math.sqrt(5), generator=generator)
            bound = 1.0 / math.sqrt(layer.in_features)
            layer.bias.uniform_(-bound, bound, generator=generator)
    return nn.Sequential(layers[0], nn.ReLU(), layers[1])


def reward_to_go(rewards: torch.Tensor, gamma: float) -> torch.Tensor:
    """R_t = r_t + gamma R_{t+1}, R_T = 0."""
    R = torch.zeros_like(rewards)
    running = 0.0
    for t in reversed(range(len(rewards))):
        running = float(rewards[t]) + gamma * running
        R[t] = running
    return R


class GaussianActor(nn.Module):
    """pi(a|s) = N(mu(s), diag(exp(log_std)^2)): mu an MLP, log_std a learnt vector (one per dimension)."""

    def __init__(self, obs_size: int, hidden: int, action_dim: int, generator: torch.Generator):
        super().__init__()
        self.mean = make_mlp(obs_size, hidden, action_dim, generator)
        self.log_std = nn.Parameter(torch.full((action_dim,), LOG_STD_INIT, dtype=DTYPE))

    def log_prob(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        mean = self.mean(states)
        dist = torch.distributions.Normal(mean, self.log_std.exp())
        return dist.log_prob(actions.reshape(mean.shape)).sum(dim=-1)


def log_pi(actor: nn.Module, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """log pi(a_t | s_t; theta) for each row."""
    if isinstance(actor, GaussianActor):
        return actor.log_prob(states, actions)
    return torch.log_softmax(actor(states), dim=-1).gather(-1, actions.reshape(-1, 1)).reshape(-1)


class _Agent:
    def __init__(self, obs_size: int, num_actions: int, hidden: int, *, beta: float, gamma: float,
                 lr_actor: float, lr_critic: float, seed: int, critic: bool, action_dim: int = 0):
        self.beta, self.gamma = float(beta), float(gamma)
        generator = torch.Generator().manual_seed(int(seed))
        self.continuous = action_dim > 0
        self.actor = (GaussianActor(obs_size, hidden, action_dim, generator) if self.continuous
                      else make_mlp(obs_size, hidden, num_actions, generator))
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=lr_actor)
        if critic:
            self.critic = make_mlp(obs_size, hidden, 1, generator)
            self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=lr_critic)

    def _actions(self, actions) -> torch.Tensor:
        """Taken actions as a tensor: int64 (discrete) or float64 rows of action_dim (continuous)."""
        return torch.as_tensor(np.asarray(actions), dtype=DTYPE if self.continuous else torch.int64)

    @staticmethod
    def _descend(opt: torch.optim.Optimizer, loss: torch.Tensor) -> None:
        opt.zero_grad()
        loss.backward()
        opt.step()


class RReinforce(_Agent):
    """Alg. 1 (R-REINFORCE); beta = 0 is REINFORCE. One Adam step per finished episode."""

    def __init__(self, obs_size, num_actions, hidden=16, *, beta=0.0, gamma=0.99, lr_actor=1e-3,
                 seed=0, weight_form="alg1", lr_critic=None, action_dim=0):
        super().__init__(obs_size, num_actions, hidden, beta=beta, gamma=gamma, lr_actor=lr_actor,
                         lr_critic=0.0, seed=seed, critic=False, action_dim=action_dim)
        self.weight_form = weight_form

    def update(self, states: Sequence, actions: Sequence[int], rewards: Sequence[float], final_state=None) -> None:
        s = torch.as_tensor(states, dtype=DTYPE)
        a = self._actions(actions)
        r = torch.as_tensor(rewards, dtype=DTYPE)
        R = reward_to_go(r, self.gamma)
        discount = self.gamma ** torch.arange(len(R), dtype=DTYPE)           # gamma^t
        beta = self.beta
        if self.weight_form in ("exact", "exact_whole"):
            # the score-function gradient of (1/beta) E[e^{beta R_0}]; P_t: discounted rewards before t
            P = torch.cumsum(discount * r, 0) - discount * r
            if beta == 0.0:
                weight = discount * R                                         # gamma^t R_t
            elif self.weight_form == "exact":
                weight = (torch.exp(beta * R[0]) - torch.exp(beta * P)) / beta   # causal
            else:
                weight = torch.exp(beta * R[0]).expand_as(R) / beta            # whole episode
            loss = -(weight * log_pi(self.actor, s, a)).sum()
            self._descend(self.actor_opt, loss)
            return
        if beta == 0.0:
            weight = R                                                        # REINFORCE: R_t
        elif self.weight_form == "alg1":
            weight = torch.exp(beta * R) / beta                               # Alg. 1: (1/beta) e^{beta R_t}
        else:
            weight = torch.expm1(beta * R) / beta                             # minus the constant 1/beta
        # Alg. 1's T steps theta += alpha gamma^t w_t grad log pi on the episode, summed into one step
        loss = -(discount * weight * log_pi(self.actor, s, a)).sum()
        self._descend(self.actor_opt, loss)


class AuthorsReinforce(RReinforce):
    """The REINFORCE of the authors' released code (rsrl.py, risk objective 'BETA', no baseline):
    weight beta e^{beta R_t} (beta, not 1/beta; R_t at beta = 0), no gamma^t, and the loss
    AVERAGED over the episode's steps."""

    def update(self, states: Sequence, actions: Sequence[int], rewards: Sequence[float], final_state=None) -> None:
        s = torch.as_tensor(states, dtype=DTYPE)
        a = self._actions(actions)
        R = reward_to_go(torch.as_tensor(rewards, dtype=DTYPE), self.gamma)
        weight = R if self.beta == 0.0 else self.beta * torch.exp(self.beta * R)
        loss = -(weight * log_pi(self.actor, s, a)).mean()
        self._descend(self.actor_opt, loss)


class ReinforceBaseline(_Agent):
    """REINFORCE with a learned state-value baseline V(s) (risk-neutral), one step per episode."""

    def __init__(self, obs_size, num_actions, hidden=16, *, beta=0.0, gamma=0.99, lr_actor=1e-3,
                 lr_critic=1e-3, seed=0, action_dim=0):
        if beta != 0.0:
            raise ValueError("reinforce_baseline is risk-neutral: beta must be 0")
        super().__init__(obs_size, num_actions, hidden, beta=0.0, gamma=gamma, lr_actor=lr_actor,
                         lr_critic=lr_critic, seed=seed, critic=True, action_dim=action_dim)

    def update(self, states, actions, rewards, final_state=None) -> None:
        s = torch.as_tensor(states, dtype=DTYPE)
        a = self._actions(actions)
        R = reward_to_go(torch.as_tensor(rewards, dtype=DTYPE), self.gamma)
        discount = self.gamma ** torch.arange(len(R), dtype=DTYPE)
        V = self.critic(s).reshape(-1)
        actor_loss = -(discount * (R - V.detach()) * log_pi(self.actor, s, a)).sum()
        critic_loss = ((V - R) ** 2).mean()
        self._descend(self.actor_opt, actor_loss)
        self._descend(self.critic_opt, critic_loss)


class AuthorsReinforceBaseline(ReinforceBaseline):
    """The authors' REINFORCE with a baseline (risk-neutral): advantage A_t = R_t + gamma V(s_T) - V(s_t),
    V(s_T) the critic's (detached) value of the state after the last step, also at a terminal
    state; actor loss -mean_t A_t log pi (no gamma^t), critic loss mean_t A_t^2."""

    def update(self, states, actions, rewards, final_state=None) -> None:
        s = torch.as_tensor(states, dtype=DTYPE)
        a = self._actions(actions)
        R = reward_to_go(torch.as_tensor(rewards, dtype=DTYPE), self.gamma)
        V = self.critic(s).reshape(-1)
        V_after = self.critic(torch.as_tensor(final_state, dtype=DTYPE).reshape(1, -1)).reshape(()).detach()
        advantage = R + self.gamma * V_after - V
        actor_loss = -(advantage.detach() * log_pi(self.actor, s, a)).mean()
        critic_loss = advantage.pow(2).mean()
        self._descend(self.actor_opt, actor_loss)
        self._descend(self.critic_opt, critic_loss)


class RActorCritic(_Agent):
    """Alg. 2 (R-AC), one update per step; beta = 0 is the online actor-critic of eq. (ac).

    The critic network outputs v(s) and Vbar(s) = exp(beta v(s)): positive for every beta, as
    Vbar = E[e^{beta R}] must be, and v is in reward units (at beta = 0 it is the usual value).
    """

    def __init__(self, obs_size, num_actions, hidden=16, *, beta=0.0, gamma=0.99, lr_actor=1e-3,
                 lr_critic=1e-3, seed=0, action_dim=0):
        super().__init__(obs_size, num_actions, hidden, beta=beta, gamma=gamma, lr_actor=lr_actor,
                         lr_critic=lr_critic, seed=seed, critic=True, action_dim=action_dim)

    def Vbar(self, s: torch.Tensor) -> torch.Tensor:
        return torch.exp(self.beta * self.critic(s).reshape(-1))

    def update(self, state, action: int, reward: float, next_state, terminated: bool, t: int) -> None:
        beta, gamma = self.beta, self.gamma
        s = torch.as_tensor(state, dtype=DTYPE).reshape(1, -1)
        s1 = torch.as_tensor(next_state, dtype=DTYPE).reshape(1, -1)
        a = self._actions([action])
        discount = gamma ** t                                                 # gamma^t
        v_s = self.critic(s).reshape(-1)
        with torch.no_grad():
            # v(s_{t+1}) = 0 (Vbar = 1) at a true terminal state; a time-limit truncation bootstraps
            v_next = torch.zeros(1, dtype=DTYPE) if terminated else self.critic(s1).reshape(-1)
        if beta == 0.0:
            delta = (reward + gamma * v_next - v_s).detach()                  # TD error
            actor_loss = -(discount * delta * log_pi(self.actor, s, a)).sum()
            critic_loss = -(discount * delta * v_s).sum()                     # w += alpha_bar gamma^t delta grad v
        else:
            Vbar_s = torch.exp(beta * v_s)
            R_hat = beta * reward + gamma * (beta * v_next)                   # beta r_t + gamma log Vbar(s_{t+1})
            td = (torch.exp(R_hat) - Vbar_s).detach()                         # e^{R_hat} - Vbar(s_t; w_t)
            # Actor: theta += alpha gamma^t (1/beta) td grad log pi. The paper prints 1/|beta|; with
            # Vbar(terminal) = 1 that ascends the wrong way for beta < 0. 1/beta is the gradient of
            # the paper's objective (1/beta) E[e^{beta R}] and tends to eq. (ac) as beta -> 0.
            actor_loss = -(discount * td / beta * log_pi(self.actor, s, a)).sum()
            # Critic: w += alpha_bar gamma^t td grad Vbar(s_t), divided by the constant beta^2 (a
            # constant scale that Adam removes; kept, the step would vanish like beta^2 as beta -> 0).
            critic_loss = -(discount * td / beta ** 2 * Vbar_s).sum()
        self._descend(self.actor_opt, actor_loss)
        self._descend(self.critic_opt, critic_loss)


class AuthorsActorCritic(_Agent):
    """The R-AC update of the authors' released code (rsrl.py, look_ahead = 1, objective 'BETA').

    Differs from Alg. 2 above in four ways:
      * the critic outputs Vbar(s) directly (an unconstrained linear output);
      * its target is exp(beta r_t + gamma log(relu(Vbar(s_{t+1})) + 1e-15)) with Vbar := 0 at a
        terminal state, i.e. log Vbar(terminal) = -34.5 instead of 0;
      * the actor's weight is (target - Vbar(s_t)) |beta|, negated for beta < 0 on a task whose
        rewards are negative (Acrobot): `reward_sign` says which;
      * the losses are gamma^t |weight| log pi and gamma^t (target - Vbar(s_t))^2, one Adam per
        network (the authors use one learning rate for both).
    At beta = 0 it is the usual online actor-critic.
    """

    TERMINAL_FLOOR = 1e-15

    def __init__(self, obs_size, num_actions, hidden=16, *, beta=0.0, gamma=0.99, lr_actor=1e-3,
                 lr_critic=1e-3, seed=0, reward_sign=1.0, action_dim=0):
        super().__init__(obs_size, num_actions, hidden, beta=beta, gamma=gamma, lr_actor=lr_actor,
                         lr_critic=lr_critic, seed=seed, critic=True, action_dim=action_dim)
        self.reward_sign = float(reward_sign)

    def update(self, state, action: int, reward: float, next_state, terminated: bool, t: int) -> None:
        beta, gamma = self.beta, self.gamma
        s = torch.as_tensor(state, dtype=DTYPE).reshape(1, -1)
        s1 = torch.as_tensor(next_state, dtype=DTYPE).reshape(1, -1)
        a = self._actions([action])
        values = self.critic(s).reshape(-1)
        new_value = self.critic(s1).reshape(-1).detach()
        if terminated:
            new_value = new_value * 0
        if beta != 0.0:
            advantage_critic = torch.exp(beta * reward + gamma * torch.log(self.TERMINAL_FLOOR + torch.relu(new_value))) - values
            sign = -1.0 if (self.reward_sign < 0 and beta < 0) else 1.0
            advantage_actor = sign * advantage_critic * abs(beta)
        else:
            advantage_critic = reward + gamma * new_value - values
            advantage_actor = advantage_critic
        actor_loss = -gamma ** t * (log_pi(self.actor, s, a) * advantage_actor.detach()).mean()
        critic_loss = gamma ** t * advantage_critic.pow(2).mean()
        self._descend(self.actor_opt, actor_loss)
        self._descend(self.critic_opt, critic_loss)
