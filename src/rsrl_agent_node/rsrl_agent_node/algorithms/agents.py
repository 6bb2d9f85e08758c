"""R-REINFORCE (Alg. 1), REINFORCE with a learned baseline, and R-AC (Alg. 2), batched over K agents.

One implementation of the maths for every K (the ROS node uses K = 1, sweeps use K = 64): agent
k owns its seed, beta, alpha (lr_actor) and alpha_bar (lr_critic); all agents share the
algorithm, obs size, action count, hidden width h and gamma, and step together. The maths
(phi_beta, the 1/beta vs 1/|beta| choice, dropped beta^2, gradient units) is derived in
weights.py; this file reads top to bottom against Alg. 1 / Alg. 2.

Online interface (identical for a ROS topic loop and a local gymnasium loop):
    agents = make_agents("r_ac", obs_size, num_actions, hidden, beta=[...], gamma=0.99,
                         lr_actor=[...], lr_critic=[...], seed=[...])   # scalars broadcast to K
    a = agents.act(obs)                                   # obs [K, D] -> int64 [K]
    agents.observe(reward, next_obs, terminated, truncated)   # [K], [K, D], [K] bool, [K] bool
After a done (terminated or truncated) the next act() starts a new episode for that agent (t = 0);
next_obs at a done is the *final* observation of the episode (used to bootstrap a truncation).
"""
from __future__ import annotations

import math
from typing import Dict, List, Optional, Sequence, Union

import numpy as np
import torch
import torch.nn.functional as F

from .batched_adam import BatchedAdam
from .policy import DTYPE, BatchedMLP
from .rng import sample_categorical, uniforms
from .weights import (phi, r_reinforce_unit, r_reinforce_weights, reward_to_go, td_error)

ALGORITHMS = ("r_reinforce", "reinforce_baseline", "r_ac")
_ALIASES = {
    "r_reinforce": "r_reinforce", "r-reinforce": "r_reinforce", "rreinforce": "r_reinforce",
    "reinforce": "r_reinforce",
    "reinforce_baseline": "reinforce_baseline", "reinforce-baseline": "reinforce_baseline",
    "reinforce_bl": "reinforce_baseline",
    "r_ac": "r_ac", "r-ac": "r_ac", "rac": "r_ac", "oac": "r_ac",
}
FORMAT = "rsrl-agents-v1"

ArrayLike = Union[float, int, Sequence[float], np.ndarray, torch.Tensor]


def _per_agent(x: ArrayLike, K: int, dtype, name: str) -> torch.Tensor:
    t = torch.as_tensor(np.asarray(x.detach().cpu() if torch.is_tensor(x) else x), dtype=dtype).reshape(-1)
    if t.numel() == 1:
        t = t.expand(K)
    if t.numel() != K:
        raise ValueError(f"{name} has {t.numel()} entries but there are {K} agents")
    return t.clone().contiguous()


def _length(x) -> int:
    if torch.is_tensor(x) or isinstance(x, np.ndarray):
        return int(np.asarray(x).size)
    if isinstance(x, (list, tuple)):
        return len(x)
    return 1


class BatchedAgents:
    """Common part: the actor pi(a|s; theta), sampling, episode bookkeeping, counters."""

    algorithm = "base"
    has_critic = False

    def __init__(self, obs_size: int, num_actions: int, hidden: int = 16, beta: ArrayLike = 0.0,
                 gamma: float = 0.99, lr_actor: ArrayLike = 1e-3, lr_critic: ArrayLike = 1e-3,
                 seed: ArrayLike = 0, num_agents: Optional[int] = None):
        K = num_agents or max(_length(beta), _length(lr_actor), _length(lr_critic), _length(seed))
        if not 0.0 < float(gamma) <= 1.0:
            raise ValueError(f"gamma must be in (0, 1], got {gamma} (the units use t log gamma)")
        self.K, self.obs_size, self.num_actions, self.hidden = int(K), int(obs_size), int(num_actions), int(hidden)
        self.gamma = float(gamma)
        self.beta = _per_agent(beta, K, torch.float64, "beta")
        self.lr_actor = _per_agent(lr_actor, K, torch.float64, "lr_actor")        # alpha
        self.lr_critic = _per_agent(lr_critic, K, torch.float64, "lr_critic")     # alpha_bar
        self.seed = _per_agent(seed, K, torch.int64, "seed")
        for name, lr in (("lr_actor", self.lr_actor), ("lr_critic", self.lr_critic)):
            if bool((lr < 0).any()) or not bool(torch.isfinite(lr).all()):
                raise ValueError(f"{name} must be finite and >= 0, got {lr.tolist()}")
        if not bool(torch.isfinite(self.beta).all()):
            raise ValueError(f"beta must be finite, got {self.beta.tolist()}")
        self._check_beta()
        # Agent k draws its initial weights from its own generator, actor first then critic,
        # exactly as a K = 1 agent with seed_k would.
        gens = [torch.Generator().manual_seed(int(s)) for s in self.seed.tolist()]
        self.actor = BatchedMLP(obs_size, hidden, num_actions, gens)
        self.actor_opt = BatchedAdam([self.actor.flat], self.lr_actor)
        if self.has_critic:
            self.critic = BatchedMLP(obs_size, hidden, 1, gens)
            self.critic_opt = BatchedAdam([self.critic.flat], self.lr_critic)
        # sampling: counter-based, so agent k's draws do not depend on K
        self.rng_counter = torch.zeros(K, dtype=torch.int64)
        # episode state
        self.t = torch.zeros(K, dtype=torch.int64)                # step index within the episode
        self.pending = torch.zeros(K, dtype=torch.bool)           # act() called, observe() due
        self.last_obs = torch.zeros(K, obs_size, dtype=DTYPE)
        self.last_action = torch.zeros(K, dtype=torch.int64)
        self.episode_return = torch.zeros(K, dtype=DTYPE)
        # counters
        self.episodes_completed = torch.zeros(K, dtype=torch.int64)
        self.updates_done = torch.zeros(K, dtype=torch.int64)
        self.steps_done = torch.zeros(K, dtype=torch.int64)
        self.last_episode_return = torch.full((K,), float("nan"), dtype=DTYPE)
        self._train = True
        self.greedy = False                                       # only used when train is False
        # the last update's loss gradients (descent direction) and their units e^{c}
        self.last_grads: Dict[str, List[torch.Tensor]] = {}
        self.last_units: Dict[str, torch.Tensor] = {}

    # ------------------------------------------------------------------ configuration
    def _check_beta(self) -> None:
        pass

    @property
    def train(self) -> bool:
        return self._train

    @train.setter
    def train(self, flag: bool) -> None:
        """Switch learning on/off. Episodes in progress are abandoned so no update ever learns
        from an episode that was partly played by a frozen policy."""
        flag = bool(flag)
        if flag != self._train:
            self.abandon_episode(self.t > 0)
        self._train = flag

    def hyperparameters(self) -> Dict[str, object]:
        return {"algorithm": self.algorithm, "obs_size": self.obs_size, "num_actions": self.num_actions,
                "hidden": self.hidden, "gamma": self.gamma, "beta": self.beta.tolist(),
                "lr_actor": self.lr_actor.tolist(), "lr_critic": self.lr_critic.tolist(),
                "seed": self.seed.tolist(), "num_agents": self.K}

    # ------------------------------------------------------------------ acting
    def _obs(self, obs) -> torch.Tensor:
        # a copy: the caller may reuse/mutate its array before observe() (s_t must not change)
        x = torch.as_tensor(np.asarray(obs), dtype=DTYPE).reshape(self.K, self.obs_size).clone()
        if not bool(torch.isfinite(x).all()):
            raise ValueError("observation contains inf/NaN")
        return x

    @torch.no_grad()
    def probs(self, obs) -> torch.Tensor:
        return torch.softmax(self.actor(self._obs(obs)), dim=-1)

    @torch.no_grad()
    def act(self, obs) -> torch.Tensor:
        """a_t ~ pi(.|s_t; theta) for every agent; obs [K, D] -> int64 [K]."""
        x = self._obs(obs)
        p = torch.softmax(self.actor(x), dim=-1)
        u = uniforms(self.seed, self.rng_counter)
        self.rng_counter += 1
        a = p.argmax(dim=-1) if (self.greedy and not self._train) else sample_categorical(p, u)
        self.last_obs = x
        self.last_action = a
        self.pending = torch.ones(self.K, dtype=torch.bool)
        return a

    # ------------------------------------------------------------------ observing
    def observe(self, reward, next_obs, terminated, truncated) -> torch.Tensor:
        """Record r_t, s_{t+1} for every agent and learn when the algorithm says.

        Returns the bool [K] mask of agents whose parameters were updated by this call.
        """
        if not bool(self.pending.all()):
            raise RuntimeError("observe() called for an agent without a preceding act()")
        r = torch.as_tensor(np.asarray(reward), dtype=DTYPE).reshape(self.K)
        s1 = self._obs(next_obs)
        term = torch.as_tensor(np.asarray(terminated), dtype=torch.bool).reshape(self.K)
        trunc = torch.as_tensor(np.asarray(truncated), dtype=torch.bool).reshape(self.K)
        done = term | trunc
        updated = torch.zeros(self.K, dtype=torch.bool)
        if self._train:
            updated = self._learn(r, s1, term, done)
        self.episode_return += r
        self.t += 1
        self.steps_done += 1
        self.pending = torch.zeros(self.K, dtype=torch.bool)
        # a done closes the episode: the next act() is t = 0 of a new one
        self.episodes_completed += done.to(torch.int64)
        self.last_episode_return = torch.where(done, self.episode_return, self.last_episode_return)
        self.episode_return = torch.where(done, torch.zeros_like(self.episode_return), self.episode_return)
        self.t = torch.where(done, torch.zeros_like(self.t), self.t)
        self.updates_done += updated.to(torch.int64)
        return updated

    def abandon_episode(self, mask=None) -> None:
        """Drop the current partial episode of the agents in mask without learning from it
        (e.g. a step message went missing). For R-AC, updates already made stay made."""
        mask = torch.ones(self.K, dtype=torch.bool) if mask is None else \
            torch.as_tensor(np.asarray(mask), dtype=torch.bool).reshape(self.K)
        self.t = torch.where(mask, torch.zeros_like(self.t), self.t)
        self.pending = self.pending & ~mask
        self.episode_return = torch.where(mask, torch.zeros_like(self.episode_return), self.episode_return)

    def _learn(self, r, s1, term, done) -> torch.Tensor:
        raise NotImplementedError

    # ------------------------------------------------------------------ state
    def state_dict(self) -> Dict[str, object]:
        sd: Dict[str, object] = {
            "format": FORMAT, "hyper": self.hyperparameters(),
            "actor": self.actor.flat.detach().clone(),
            "actor_opt": self.actor_opt.state_dict(),
            "rng_counter": self.rng_counter.clone(), "t": self.t.clone(), "pending": self.pending.clone(),
            "last_obs": self.last_obs.clone(), "last_action": self.last_action.clone(),
            "episode_return": self.episode_return.clone(),
            "episodes_completed": self.episodes_completed.clone(), "updates_done": self.updates_done.clone(),
            "steps_done": self.steps_done.clone(), "last_episode_return": self.last_episode_return.clone(),
            "train": self._train, "greedy": bool(self.greedy),
        }
        if self.has_critic:
            sd["critic"] = self.critic.flat.detach().clone()
            sd["critic_opt"] = self.critic_opt.state_dict()
        return sd

    def load_state_dict(self, sd: Dict[str, object]) -> None:
        with torch.no_grad():
            self.actor.flat.copy_(sd["actor"])
            if self.has_critic:
                self.critic.flat.copy_(sd["critic"])
        self.actor_opt.load_state_dict(sd["actor_opt"])
        if self.has_critic:
            self.critic_opt.load_state_dict(sd["critic_opt"])
        for name in ("rng_counter", "t", "pending", "last_obs", "last_action", "episode_return",
                     "episodes_completed", "updates_done", "steps_done", "last_episode_return"):
            setattr(self, name, sd[name].clone())
        self._train = bool(sd["train"])
        self.greedy = bool(sd["greedy"])


class _EpisodeBuffer:
    """Per-agent storage of one episode (s_t, a_t, r_t), padded to the longest; grows by doubling."""

    def __init__(self, K: int, D: int, cap: int = 256):
        self.obs = torch.zeros(K, cap, D, dtype=DTYPE)
        self.act = torch.zeros(K, cap, dtype=torch.int64)
        self.rew = torch.zeros(K, cap, dtype=DTYPE)

    def put(self, t: torch.Tensor, obs, act, rew) -> None:
        need = int(t.max()) + 1
        if need > self.obs.shape[1]:
            cap = max(need, 2 * self.obs.shape[1])
            K, old, D = self.obs.shape
            for name in ("obs", "act", "rew"):
                buf = getattr(self, name)
                new = torch.zeros((K, cap) + tuple(buf.shape[2:]), dtype=buf.dtype)
                new[:, :old] = buf
                setattr(self, name, new)
        k = torch.arange(t.shape[0])
        self.obs[k, t] = obs
        self.act[k, t] = act
        self.rew[k, t] = rew


class RReinforce(BatchedAgents):
    """Risk-sensitive REINFORCE (Alg. 1); beta = 0 is plain REINFORCE. One update per episode.

    Alg. 1 loops over t applying theta += alpha gamma^t (1/beta) e^{beta R_t} grad log pi(a_t|s_t)
    with the episode's fixed trajectory; we apply the sum of those T terms as one Adam step at the
    end of the episode (the usual implementation), with the constant 1/beta removed:
        weight_t = gamma^t phi_beta(R_t)           (see weights.py for why this is unbiased)
    carried in the unit c = max(0, max_t beta R_t) so e^{beta R} never overflows.
    """

    algorithm = "r_reinforce"

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.buffer = _EpisodeBuffer(self.K, self.obs_size)

    def state_dict(self) -> Dict[str, object]:
        sd = super().state_dict()
        T = int(self.t.max())  # the in-progress episodes, so a restore continues them exactly
        sd["buffer"] = {"obs": self.buffer.obs[:, :T].clone(), "act": self.buffer.act[:, :T].clone(),
                        "rew": self.buffer.rew[:, :T].clone()}
        return sd

    def load_state_dict(self, sd: Dict[str, object]) -> None:
        super().load_state_dict(sd)
        buf = sd["buffer"]
        T = buf["obs"].shape[1]
        self.buffer = _EpisodeBuffer(self.K, self.obs_size, cap=max(256, T))
        self.buffer.obs[:, :T] = buf["obs"]
        self.buffer.act[:, :T] = buf["act"]
        self.buffer.rew[:, :T] = buf["rew"]

    def _episode_batch(self, done: torch.Tensor):
        """The finished episodes of the agents in `done` as padded [n, T, ...] tensors."""
        idx = torch.nonzero(done).flatten()
        length = self.t[idx] + 1                              # t was not yet incremented
        T = int(length.max())
        valid = torch.arange(T).unsqueeze(0) < length.unsqueeze(1)
        return (idx, self.buffer.obs[idx, :T], self.buffer.act[idx, :T], self.buffer.rew[idx, :T], valid)

    def _log_pi(self, idx, obs, act) -> torch.Tensor:
        logits = self.actor(obs, idx)                         # [n, T, A]
        return F.log_softmax(logits, dim=-1).gather(-1, act.unsqueeze(-1)).squeeze(-1)

    def _learn(self, r, s1, term, done) -> torch.Tensor:
        self.buffer.put(self.t, self.last_obs, self.last_action, r)
        if not bool(done.any()):
            return torch.zeros(self.K, dtype=torch.bool)
        idx, obs, act, rew, valid = self._episode_batch(done)
        self._update(idx, obs, act, rew, valid, done)
        return done.clone()

    def _update(self, idx, obs, act, rew, valid, done) -> None:
        beta = self.beta[idx]
        R = reward_to_go(rew, valid, self.gamma)                      # R_t (discounted reward-to-go)
        c = r_reinforce_unit(R, valid, beta)                          # unit e^{c} of this episode
        w = r_reinforce_weights(R, valid, beta, self.gamma, c)        # gamma^t phi_beta(R_t) e^{-c}
        log_pi = self._log_pi(idx, obs, act)
        actor_loss = -(w * log_pi).sum()                              # ascend sum_t w_t log pi
        grads = torch.autograd.grad(actor_loss, [self.actor.flat])
        unit = torch.zeros(self.K, dtype=torch.float64)
        unit[idx] = c
        self.actor_opt.step(grads, mask=done, unit=unit)
        self.last_grads = {"actor": self.actor.unflatten(grads[0])}
        self.last_units = {"actor": unit}


class ReinforceBaseline(RReinforce):
    """REINFORCE with a learned state-value baseline (risk-neutral only, beta must be 0).

    Actor weight gamma^t (R_t - V(s_t)) with V detached (a state-dependent baseline, unbiased);
    the critic V is fit at episode end by one Adam step (lr alpha_bar) on the MSE to R_t.
    """

    algorithm = "reinforce_baseline"
    has_critic = True

    def _check_beta(self) -> None:
        if bool((self.beta != 0).any()):
            raise ValueError("reinforce_baseline is the risk-neutral baseline method: beta must be 0 "
                             f"(got {self.beta.tolist()}); use r_reinforce for beta != 0")

    def _update(self, idx, obs, act, rew, valid, done) -> None:
        R = reward_to_go(rew, valid, self.gamma)
        V = self.critic(obs, idx).squeeze(-1)                         # V(s_t) [n, T]
        gamma_t = self.gamma ** torch.arange(R.shape[1], dtype=DTYPE)
        w = torch.where(valid, gamma_t * (R - V.detach()), torch.zeros_like(R))
        log_pi = self._log_pi(idx, obs, act)
        actor_loss = -(w * log_pi).sum()
        n_valid = valid.sum(dim=1).to(DTYPE)
        critic_loss = (torch.where(valid, (V - R) ** 2, torch.zeros_like(R)).sum(dim=1) / n_valid).sum()
        ga = torch.autograd.grad(actor_loss, [self.actor.flat])
        gc = torch.autograd.grad(critic_loss, [self.critic.flat])
        self.actor_opt.step(ga, mask=done)
        self.critic_opt.step(gc, mask=done)
        zero = torch.zeros(self.K, dtype=torch.float64)
        self.last_grads = {"actor": self.actor.unflatten(ga[0]), "critic": self.critic.unflatten(gc[0])}
        self.last_units = {"actor": zero, "critic": zero}


class RActorCritic(BatchedAgents):
    """Risk-sensitive online actor-critic (Alg. 2); beta = 0 is the risk-neutral OAC of eq. (ac).

    Critic output v_w(s) in reward units, Vbar(s) = exp(beta v(s)). At every step t:
        delta_t   = r_t + gamma v(s_{t+1}) - v(s_t)     (v(s_{t+1}) := 0 at a true terminal,
                                                           bootstrapped at a truncation; detached)
        actor:  theta += alpha     gamma^t e^{ beta v(s_t)} phi_beta(delta_t) grad log pi(a_t|s_t)
                (= Alg. 2 with 1/beta, NOT the printed 1/|beta| -- see weights.py: 1/|beta| ascends
                 the wrong way for beta < 0 with Vbar(terminal) = 1)
        critic: w     += alpha_bar gamma^t e^{2beta v(s_t)} phi_beta(delta_t) grad v(s_t)
                (= Alg. 2's step divided by the constant beta^2)
    Both use theta_t, w_t (the values before this step's updates). The factors gamma^t e^{beta v}
    and gamma^t e^{2 beta v} are the gradient units c (so Adam sees phi_beta(delta_t) grad ...).
    """

    algorithm = "r_ac"
    has_critic = True

    def _learn(self, r, s1, term, done) -> torch.Tensor:
        s, a = self.last_obs, self.last_action
        log_pi = F.log_softmax(self.actor(s), dim=-1).gather(-1, a.unsqueeze(-1)).squeeze(-1)
        v_s = self.critic(s).squeeze(-1)                              # v_w(s_t), with grad
        with torch.no_grad():
            v_next = self.critic(s1).squeeze(-1)                      # target side, detached
        delta = td_error(r, v_s.detach(), v_next, term, self.gamma)   # 0-bootstrap only if terminated
        w = phi(delta, self.beta)                                     # normalised weight phi_beta(delta_t)
        t_log_gamma = self.t.to(DTYPE) * math.log(self.gamma)
        unit_actor = self.beta * v_s.detach() + t_log_gamma           # gamma^t e^{beta v(s_t)}
        unit_critic = 2.0 * self.beta * v_s.detach() + t_log_gamma    # gamma^t e^{2 beta v(s_t)}
        actor_loss = -(w * log_pi).sum()
        critic_loss = -(w * v_s).sum()
        ga = torch.autograd.grad(actor_loss, [self.actor.flat])
        gc = torch.autograd.grad(critic_loss, [self.critic.flat])
        self.actor_opt.step(ga, unit=unit_actor)
        self.critic_opt.step(gc, unit=unit_critic)
        self.last_grads = {"actor": self.actor.unflatten(ga[0]), "critic": self.critic.unflatten(gc[0])}
        self.last_units = {"actor": unit_actor, "critic": unit_critic}
        self.last_delta = delta
        return torch.ones(self.K, dtype=torch.bool)


_CLASSES = {"r_reinforce": RReinforce, "reinforce_baseline": ReinforceBaseline, "r_ac": RActorCritic}


def canonical_algorithm(name: str) -> str:
    key = str(name).strip().lower()
    if key not in _ALIASES:
        raise ValueError(f"unknown algorithm {name!r}; choose one of {ALGORITHMS}")
    return _ALIASES[key]


def make_agents(algorithm: str, obs_size: int, num_actions: int, hidden: int = 16, *,
                beta: ArrayLike = 0.0, gamma: float = 0.99, lr_actor: ArrayLike = 1e-3,
                lr_critic: ArrayLike = 1e-3, seed: ArrayLike = 0,
                num_agents: Optional[int] = None) -> BatchedAgents:
    """K batched agents of one algorithm; per-agent arguments are scalars (broadcast) or length-K."""
    cls = _CLASSES[canonical_algorithm(algorithm)]
    return cls(obs_size, num_actions, hidden, beta=beta, gamma=gamma, lr_actor=lr_actor,
               lr_critic=lr_critic, seed=seed, num_agents=num_agents)
