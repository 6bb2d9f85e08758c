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

Speed: the per-step path has no autograd -- the gradients of the one-hidden-layer MLPs
are written out (policy.BatchedMLP.backward, the same kernels autograd would run, so the same
bits), episode bookkeeping lives in numpy arrays (public counters are torch snapshots of them),
uniforms are pre-drawn in blocks (the stream is a pure function of (seed, counter)), and an
R-REINFORCE update touches only the agents whose episode ended.
"""
from __future__ import annotations

import math
from typing import Any, Dict, List, Optional, Sequence, Type, Union

import numpy as np
import torch

from .batched_adam import BatchedAdam
from .policy import DTYPE, BatchedMLP
from .rng import choose_actions, mixed_seeds, uniform_block
from .weights import WEIGHT_FORMS, alg1_constant_np, gamma_powers, r_reinforce_weights_np, reward_to_go_prefix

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
    if isinstance(x, list | tuple):
        return len(x)
    return 1


def _np(x):
    """numpy view of a tensor (no copy), anything else as given."""
    return x.detach().cpu().numpy() if isinstance(x, torch.Tensor) else x


def _snapshot(name: str, doc: str):
    """A public per-agent tensor backed by the numpy array self._<name>: reading gives a copy (a
    snapshot, as when it was rebuilt every step), assigning copies the values in."""
    private = "_" + name

    def get(self) -> torch.Tensor:
        return torch.from_numpy(getattr(self, private).copy())

    def set(self, value) -> None:
        arr = getattr(self, private)
        arr[...] = np.asarray(_np(value)).reshape(arr.shape)
        self._state_changed()

    return property(get, set, doc=doc)


_STATE = ("rng_counter", "t", "pending", "last_obs", "last_action", "episode_return",
          "episodes_completed", "updates_done", "steps_done", "last_episode_return", "last_episode_length",
          "frozen")
_UNIFORM_BLOCK = 64


class BatchedAgents:
    """Common part: the actor pi(a|s; theta), sampling, episode bookkeeping, counters."""

    algorithm = "base"
    variant = "paper"
    has_critic = False

    rng_counter = _snapshot("rng_counter", "int64 [K]: uniforms drawn so far (sampling state)")
    t = _snapshot("t", "int64 [K]: step index within the current episode")
    pending = _snapshot("pending", "bool [K]: act() called, observe() due")
    last_obs = _snapshot("last_obs", "float64 [K, D]: s_t of the last act()")
    last_action = _snapshot("last_action", "int64 [K]: a_t of the last act()")
    episode_return = _snapshot("episode_return", "float64 [K]: undiscounted return so far")
    episodes_completed = _snapshot("episodes_completed", "int64 [K]")
    updates_done = _snapshot("updates_done", "int64 [K]")
    steps_done = _snapshot("steps_done", "int64 [K]")
    last_episode_return = _snapshot("last_episode_return", "float64 [K]: NaN before the first episode end")
    last_episode_length = _snapshot("last_episode_length", "int64 [K]: steps of the last finished episode")
    frozen = _snapshot("frozen", "bool [K]: stop_learning() froze this agent")

    def __init__(self, obs_size: int, num_actions: int, hidden: int = 16, beta: ArrayLike = 0.0,
                 gamma: float = 0.99, lr_actor: ArrayLike = 1e-3, lr_critic: ArrayLike = 1e-3,
                 seed: ArrayLike = 0, num_agents: Optional[int] = None, critic_hidden: Optional[int] = None,
                 lr_decay_episodes: float = 0.0):
        K = num_agents or max(_length(beta), _length(lr_actor), _length(lr_critic), _length(seed))
        if not 0.0 < float(gamma) <= 1.0:
            raise ValueError(f"gamma must be in (0, 1], got {gamma} (the units use t log gamma)")
        self.K, self.obs_size, self.num_actions, self.hidden = int(K), int(obs_size), int(num_actions), int(hidden)
        self.critic_hidden = int(hidden if critic_hidden is None else critic_hidden)
        # step sizes alpha_n = alpha / (1 + n / tau) after n training episodes (0: constant): the
        # decreasing steps of stochastic approximation, which Alg. 2's convergence argument assumes
        self.lr_decay_episodes = float(lr_decay_episodes)
        if not (math.isfinite(self.lr_decay_episodes) and self.lr_decay_episodes >= 0):
            raise ValueError(f"lr_decay_episodes must be >= 0 (0 = constant step sizes), got {lr_decay_episodes}")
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
        # beta is fixed for the agents' lifetime: the pieces of phi_beta that depend on it only
        self._beta_np = self.beta.numpy()
        self._beta_zero = self.beta == 0
        self._safe_beta = torch.where(self._beta_zero, torch.ones_like(self.beta), self.beta)
        # Agent k draws its initial weights from its own generator, actor first then critic,
        # exactly as a K = 1 agent with seed_k would.
        gens = [torch.Generator().manual_seed(int(s)) for s in self.seed.tolist()]
        self.actor = BatchedMLP(obs_size, hidden, num_actions, gens)
        self.actor_opt = BatchedAdam([self.actor.flat], self.lr_actor)
        if self.has_critic:
            self.critic = BatchedMLP(obs_size, self.critic_hidden, 1, gens)
            self.critic_opt = BatchedAdam([self.critic.flat], self.lr_critic)
        # sampling: counter-based, so agent k's draws do not depend on K
        self._mixed_seed = mixed_seeds(self.seed)
        self._rng_counter = np.zeros(K, dtype=np.int64)
        # episode state
        self._t = np.zeros(K, dtype=np.int64)                 # step index within the episode
        self._pending = np.zeros(K, dtype=bool)                # act() called, observe() due
        self._last_obs = np.zeros((K, obs_size))
        self._last_action = np.zeros(K, dtype=np.int64)
        self._episode_return = np.zeros(K)
        # counters
        self._episodes_completed = np.zeros(K, dtype=np.int64)
        self._updates_done = np.zeros(K, dtype=np.int64)
        self._steps_done = np.zeros(K, dtype=np.int64)
        self._last_episode_return = np.full(K, np.nan)
        self._last_episode_length = np.zeros(K, dtype=np.int64)
        self._frozen = np.zeros(K, dtype=bool)                   # stop_learning() was called
        self._train = True
        self.greedy = False                                       # only used when train is False
        # the last update's loss gradients (descent direction) and their units e^{c}, see last_grads
        self._last_update: Dict[str, Any] = {}
        self._state_changed()

    def _state_changed(self) -> None:
        """Episode state was set from outside (load_state_dict, a property): redo derived caches."""
        self._uniforms: Optional[np.ndarray] = None           # pre-drawn block, refilled on demand
        self._uniform_pos = _UNIFORM_BLOCK
        self._t_bound = int(self._t.max())                    # an upper bound of t.max()
        self._last_obs_t = torch.from_numpy(self._last_obs.reshape(self.K, 1, self.obs_size))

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
            self.abandon_episode(self._t > 0)
        self._train = flag

    def hyperparameters(self) -> Dict[str, object]:
        return {"algorithm": self.algorithm, "obs_size": self.obs_size, "num_actions": self.num_actions,
                "hidden": self.hidden, "critic_hidden": self.critic_hidden, "gamma": self.gamma, "beta": self.beta.tolist(),
                "lr_actor": self.lr_actor.tolist(), "lr_critic": self.lr_critic.tolist(),
                "seed": self.seed.tolist(), "num_agents": self.K, "variant": self.variant,
                "lr_decay_episodes": self.lr_decay_episodes}

    def stop_learning(self, mask) -> None:
        """Freeze the agents in mask [K] for good: their step sizes become 0, so their parameters
        never change again (the authors' stop-learning rule; see stop_rule.py). They keep acting."""
        self._frozen |= np.asarray(_np(mask), dtype=bool).reshape(self.K)
        self._apply_step_sizes()

    def _apply_step_sizes(self) -> None:
        """The optimisers' step sizes from alpha, alpha_bar, the decay schedule and the frozen mask."""
        factor = np.where(self._frozen, 0.0, 1.0)
        if self.lr_decay_episodes > 0:
            factor = factor / (1.0 + self._episodes_completed / self.lr_decay_episodes)
        self.actor_opt.lr = torch.from_numpy(self.lr_actor.numpy() * factor)
        if self.has_critic:
            self.critic_opt.lr = torch.from_numpy(self.lr_critic.numpy() * factor)

    # ------------------------------------------------------------------ the last update
    @property
    def last_grads(self) -> Dict[str, List[torch.Tensor]]:
        """Loss gradients (descent direction) of the last update as [W1, b1, W2, b2] per net, [K, ...]
        each (zero for agents that did not update), in units e^{last_units}."""
        out = {}
        for net in ("actor", "critic"):
            if net in self._last_update:
                rows, g = self._last_update[net]
                if rows is None:
                    full = g.copy()
                else:
                    full = np.zeros((self.K, g.shape[1]))
                    full[rows] = g
                out[net] = getattr(self, net).unflatten(torch.from_numpy(full))
        return out

    @property
    def last_units(self) -> Dict[str, torch.Tensor]:
        """Per-agent gradient units c [K] of the last update (literal gradient = last_grads * e^c)."""
        return {net: torch.from_numpy(u.copy()) for net, u in self._last_update.get("units", {}).items()}

    # ------------------------------------------------------------------ acting
    def _obs(self, obs):
        """obs [K, D] -> (numpy [K, D], torch [K, 1, D] on the same memory), checked finite."""
        # a copy: the caller may reuse/mutate its array before observe() (s_t must not change)
        x = np.array(_np(obs), dtype=np.float64).reshape(self.K, self.obs_size)
        if not np.isfinite(x).all():
            raise ValueError("observation contains inf/NaN")
        return x, torch.from_numpy(x.reshape(self.K, 1, self.obs_size))

    def _policy_probs(self, x: torch.Tensor) -> torch.Tensor:
        """pi(.|x) [K, 1, A] for x [K, 1, D]."""
        _, logits = self.actor.forward_detached(x, self.actor.detached_params())
        return torch.softmax(logits, dim=-1)

    def probs(self, obs) -> torch.Tensor:
        return self._policy_probs(self._obs(obs)[1]).squeeze(1)

    def _next_uniforms(self) -> np.ndarray:
        if self._uniform_pos == _UNIFORM_BLOCK:
            self._uniforms = uniform_block(self._mixed_seed, self._rng_counter, _UNIFORM_BLOCK)
            self._uniform_pos = 0
        assert self._uniforms is not None
        u = self._uniforms[:, self._uniform_pos]
        self._uniform_pos += 1
        self._rng_counter += 1
        return u

    def act(self, obs) -> torch.Tensor:
        """a_t ~ pi(.|s_t; theta) for every agent; obs [K, D] -> int64 [K]."""
        x_np, x = self._obs(obs)
        w1, b1, w2, b2 = self.actor._views                    # actor.forward_detached, inlined
        p = torch.softmax(torch.bmm(torch.relu(torch.bmm(x, w1) + b1), w2) + b2, dim=-1)
        u = self._next_uniforms()   # drawn in greedy mode too, so the stream position is mode-independent
        a = choose_actions(p.numpy().reshape(self.K, self.num_actions), u, greedy=self.greedy and not self._train)
        self._last_obs, self._last_obs_t = x_np, x
        self._last_action = a
        self._pending[:] = True
        return torch.from_numpy(a)   # shares memory with last_action, as before

    # ------------------------------------------------------------------ observing
    def observe(self, reward, next_obs, terminated, truncated) -> torch.Tensor:
        """Record r_t, s_{t+1} for every agent and learn when the algorithm says.

        Returns the bool [K] mask of agents whose parameters were updated by this call.
        """
        if not self._pending.all():
            raise RuntimeError("observe() called for an agent without a preceding act()")
        K = self.K
        r = np.asarray(_np(reward), dtype=np.float64).reshape(K)
        s1_np, s1 = self._obs(next_obs)
        term = np.asarray(_np(terminated), dtype=bool).reshape(K)
        trunc = np.asarray(_np(truncated), dtype=bool).reshape(K)
        done = term | trunc
        any_done = bool(done.any())
        updated = self._learn(r, s1, term, done, any_done) if self._train else None
        self._episode_return += r
        self._t += 1
        self._t_bound += 1
        self._steps_done += 1
        self._pending[:] = False
        # a done closes the episode: the next act() is t = 0 of a new one
        if any_done:
            self._episodes_completed += done
            self._last_episode_return[done] = self._episode_return[done]
            self._last_episode_length[done] = self._t[done]
            self._episode_return[done] = 0.0
            self._t[done] = 0
            if self.lr_decay_episodes > 0 and self._train:
                self._apply_step_sizes()
        if updated is None:
            return torch.zeros(K, dtype=torch.bool)
        self._updates_done += updated
        return torch.from_numpy(updated)

    def abandon_episode(self, mask=None) -> None:
        """Drop the current partial episode of the agents in mask without learning from it
        (e.g. a step message went missing). For R-AC, updates already made stay made."""
        mask = np.ones(self.K, dtype=bool) if mask is None else \
            np.asarray(_np(mask), dtype=bool).reshape(self.K)
        self._t[mask] = 0
        self._pending[mask] = False
        self._episode_return[mask] = 0.0

    def _learn(self, r: np.ndarray, s1: torch.Tensor, term: np.ndarray, done: np.ndarray,
               any_done: bool) -> Optional[np.ndarray]:
        """Learn from r_t, s_{t+1} (s1 [K, 1, D]); returns the bool [K] mask of updated agents (None: nobody)."""
        raise NotImplementedError

    def _log_pi_grad(self, x, h, logits, act, w, params) -> np.ndarray:
        """d/d theta of -(sum w log pi(act|x)) for the actor (x [n, T, D], act/w [n, T]) -> numpy [n, P]."""
        log_softmax = torch.log_softmax(logits, dim=-1)
        grad_log_pi = torch.from_numpy(-w).unsqueeze(-1)                      # d loss / d log pi
        grad_ls = torch.zeros_like(logits).scatter_add_(-1, act.unsqueeze(-1), grad_log_pi)
        # The op autograd itself runs for log_softmax's backward, called directly: that is what keeps
        # this gradient bit-identical to autograd's (reference.py). The same formula in public ops,
        # g - exp(log_softmax) * g.sum(-1), rounds differently in 4-15 % of the entries.
        grad_logits = torch._log_softmax_backward_data(grad_ls, log_softmax, -1, DTYPE)
        return self.actor.backward(x, h, grad_logits.reshape(h.shape[0], h.shape[1], -1), params)

    # ------------------------------------------------------------------ state
    def state_dict(self) -> Dict[str, Any]:
        sd: Dict[str, Any] = {
            "format": FORMAT, "hyper": self.hyperparameters(),
            "actor": self.actor.flat.detach().clone(),
            "actor_opt": self.actor_opt.state_dict(),
            "train": self._train, "greedy": bool(self.greedy),
        }
        for name in _STATE:
            sd[name] = getattr(self, name)     # snapshots
        if self.has_critic:
            sd["critic"] = self.critic.flat.detach().clone()
            sd["critic_opt"] = self.critic_opt.state_dict()
        return sd

    def load_state_dict(self, sd: Dict[str, Any]) -> None:
        with torch.no_grad():
            self.actor.flat.copy_(sd["actor"])
            if self.has_critic:
                self.critic.flat.copy_(sd["critic"])
        self.actor_opt.load_state_dict(sd["actor_opt"])
        if self.has_critic:
            self.critic_opt.load_state_dict(sd["critic_opt"])
        for name in _STATE:
            if name not in sd:        # a checkpoint from before the field existed
                continue
            value = _np(sd[name])
            old = getattr(self, "_" + name)
            setattr(self, "_" + name, np.array(value, dtype=old.dtype).reshape(old.shape))
        self._train = bool(sd["train"])
        self.greedy = bool(sd["greedy"])
        self._state_changed()


class _EpisodeBuffer:
    """Per-agent storage of one episode (s_t, a_t, r_t), padded to the longest; grows by doubling."""

    def __init__(self, K: int, D: int, cap: int = 256):
        self.obs = np.zeros((K, cap, D))
        self.act = np.zeros((K, cap), dtype=np.int64)
        self.rew = np.zeros((K, cap))
        self._k = np.arange(K)

    @property
    def capacity(self) -> int:
        return self.obs.shape[1]

    def grow(self, need: int) -> None:
        if need > self.capacity:
            cap = max(need, 2 * self.capacity)
            for name in ("obs", "act", "rew"):
                buf = getattr(self, name)
                new = np.zeros((buf.shape[0], cap) + buf.shape[2:], dtype=buf.dtype)
                new[:, :buf.shape[1]] = buf
                setattr(self, name, new)

    def put(self, t: np.ndarray, obs, act, rew) -> None:
        self.obs[self._k, t] = obs
        self.act[self._k, t] = act
        self.rew[self._k, t] = rew


class RReinforce(BatchedAgents):
    """Risk-sensitive REINFORCE (Alg. 1); beta = 0 is plain REINFORCE. One update per episode.

    Alg. 1 loops over t applying theta += alpha gamma^t (1/beta) e^{beta R_t} grad log pi(a_t|s_t)
    with the episode's fixed trajectory; we apply the sum of those T terms as one Adam step at the
    end of the episode (the usual implementation), with
        weight_t = gamma^t (1/beta) e^{beta R_t}     weight_form "alg1" (default, the paper's), or
        weight_t = gamma^t phi_beta(R_t)             weight_form "centred" (1/beta removed)
    (see weights.py for the difference), carried in the unit c = max(0, max_t beta R_t) so
    e^{beta R} never overflows.
    Agents whose episodes end together are updated in one batched pass over their padded
    episodes; the other agents are not touched.
    """

    algorithm = "r_reinforce"

    def __init__(self, *args, weight_form: str = "alg1", **kwargs):
        if weight_form not in WEIGHT_FORMS:
            raise ValueError(f"weight_form must be one of {WEIGHT_FORMS}, got {weight_form!r}")
        self.weight_form = weight_form
        super().__init__(*args, **kwargs)
        self.buffer = _EpisodeBuffer(self.K, self.obs_size)

    def hyperparameters(self) -> Dict[str, object]:
        return {**super().hyperparameters(), "weight_form": self.weight_form}

    def state_dict(self) -> Dict[str, Any]:
        sd = super().state_dict()
        T = int(self._t.max())  # the in-progress episodes, so a restore continues them exactly
        sd["buffer"] = {"obs": torch.from_numpy(self.buffer.obs[:, :T].copy()),
                        "act": torch.from_numpy(self.buffer.act[:, :T].copy()),
                        "rew": torch.from_numpy(self.buffer.rew[:, :T].copy())}
        return sd

    def load_state_dict(self, sd: Dict[str, Any]) -> None:
        super().load_state_dict(sd)
        buf = sd["buffer"]
        T = buf["obs"].shape[1]
        self.buffer = _EpisodeBuffer(self.K, self.obs_size, cap=max(256, T))
        self.buffer.obs[:, :T] = np.asarray(buf["obs"])
        self.buffer.act[:, :T] = np.asarray(buf["act"])
        self.buffer.rew[:, :T] = np.asarray(buf["rew"])

    def _learn(self, r, s1, term, done, any_done):
        if self._t_bound >= self.buffer.capacity:       # rarely: tighten the bound, grow if needed
            self._t_bound = int(self._t.max())
            self.buffer.grow(self._t_bound + 1)
        self.buffer.put(self._t, self._last_obs, self._last_action, r)
        if not any_done:
            return None
        self._update(np.flatnonzero(done))
        return done.copy()

    def _episode_batch(self, idx: np.ndarray):
        """The finished episodes of agents idx as padded [n, T, ...] arrays, their lengths and R_t."""
        length = self._t[idx] + 1                              # t was not yet incremented
        T = int(length.max())
        valid = np.arange(T) < length[:, None]
        obs = self.buffer.obs[idx, :T]
        act = self.buffer.act[idx, :T]
        R = reward_to_go_prefix(self.buffer.rew[idx, :T], length, self.gamma)   # R_t (discounted reward-to-go)
        return obs, act, valid, R

    def _update(self, idx: np.ndarray) -> None:
        obs, act, valid, R = self._episode_batch(idx)
        beta = self._beta_np[idx]
        c = np.maximum(np.where(valid, beta[:, None] * R, -np.inf).max(axis=1), 0.0)   # unit e^{c} of this episode
        w = r_reinforce_weights_np(R, valid, beta, self.gamma, c)       # gamma^t phi_beta(R_t) e^{-c}
        if self.weight_form == "alg1":
            w = w + alg1_constant_np(valid, beta, self.gamma, c)        # gamma^t (1/beta) e^{beta R_t - c}
        rows = None if idx.shape[0] == self.K else idx
        x = torch.from_numpy(obs)
        params = self.actor.detached_params(None if rows is None else torch.from_numpy(idx))
        h, logits = self.actor.forward_detached(x, params)
        grad = self._log_pi_grad(x, h, logits, torch.from_numpy(act), w, params)   # ascend sum_t w_t log pi
        self.actor_opt.step_rows([grad], rows, c)
        self._last_update = {"actor": (rows, grad), "units": {"actor": _scatter(self.K, idx, c)}}


def _scatter(K: int, idx: np.ndarray, values: np.ndarray) -> np.ndarray:
    out = np.zeros(K)
    out[idx] = values
    return out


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

    def _update(self, idx: np.ndarray) -> None:
        obs, act, valid, R = self._episode_batch(idx)
        rows = None if idx.shape[0] == self.K else idx
        x, idx_t = torch.from_numpy(obs), (None if rows is None else torch.from_numpy(idx))
        critic_params = self.critic.detached_params(idx_t)
        h_c, V = self.critic.forward_detached(x, critic_params)
        V = V.squeeze(-1).numpy()                                      # V(s_t) [n, T]
        w = np.where(valid, gamma_powers(self.gamma, R.shape[1]) * (R - V), 0.0)                    # actor loss -(sum w log pi)
        # critic loss sum_k mean_t (V - R)^2: its gradient in V, as autograd forms it
        grad_V = np.where(valid, 1.0 / valid.sum(axis=1).astype(np.float64)[:, None], 0.0) * (2.0 * (V - R))
        params = self.actor.detached_params(idx_t)
        h, logits = self.actor.forward_detached(x, params)
        ga = self._log_pi_grad(x, h, logits, torch.from_numpy(act), w, params)
        gc = self.critic.backward(x, h_c, torch.from_numpy(grad_V).unsqueeze(-1), critic_params)
        zero = np.zeros(idx.shape[0])
        self.actor_opt.step_rows([ga], rows, zero)
        self.critic_opt.step_rows([gc], rows, zero)
        self._last_update = {"actor": (rows, ga), "critic": (rows, gc),
                             "units": {"actor": np.zeros(self.K), "critic": np.zeros(self.K)}}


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
    Losses (differentiated in closed form): actor -(w log pi(a_t|s_t)), critic -(w v(s_t)),
    w = phi_beta(delta_t) held fixed.
    """

    algorithm = "r_ac"
    has_critic = True
    # Alg. 2 weighs the step at time t by gamma^t (both networks). False drops that factor, as most
    # actor-critic code does: an ablation only (scripts/rac_ablation.py "no_gamma_t"), not Alg. 2.
    discount_updates = True

    def _learn(self, r, s1, term, done, any_done):
        K = self.K
        x = self._last_obs_t                                          # s_t [K, 1, D]
        actor_params, critic_params = self.actor.detached_params(), self.critic.detached_params()
        h_a, logits = self.actor.forward_detached(x, actor_params)
        h_c, v_s = self.critic.forward_detached(x, critic_params)
        _, v_next = self.critic.forward_detached(s1, critic_params)
        v_s, v_next = v_s.reshape(K).numpy(), v_next.reshape(K).numpy()
        # td_error(): 0-bootstrap only if terminated
        delta = r + self.gamma * np.where(term, 0.0, v_next) - v_s
        delta_t = torch.from_numpy(delta)
        # phi_beta(delta_t), the normalised weight (weights.phi with beta's pieces precomputed)
        w = torch.where(self._beta_zero, delta_t, torch.expm1(self.beta * delta_t) / self._safe_beta).numpy()
        t_log_gamma = self._t.astype(np.float64) * math.log(self.gamma) * self.discount_updates
        unit_actor = self._beta_np * v_s + t_log_gamma                # gamma^t e^{beta v(s_t)}
        unit_critic = 2.0 * self._beta_np * v_s + t_log_gamma         # gamma^t e^{2 beta v(s_t)}
        ga = self._log_pi_grad(x, h_a, logits.squeeze(1), torch.from_numpy(self._last_action), w, actor_params)
        gc = self.critic.backward(x, h_c, torch.from_numpy(-w).reshape(K, 1, 1), critic_params)
        self.actor_opt.step_rows([ga], None, unit_actor)
        self.critic_opt.step_rows([gc], None, unit_critic)
        self._last_update = {"actor": (None, ga), "critic": (None, gc),
                             "units": {"actor": unit_actor, "critic": unit_critic}}
        self._last_delta = delta
        return np.ones(K, dtype=bool)

    @property
    def last_delta(self) -> torch.Tensor:
        """TD errors delta_t [K] of the last update."""
        return torch.from_numpy(self._last_delta.copy())


class AuthorsActorCritic(RActorCritic):
    """The R-AC update of the authors' released code (reference.AuthorsActorCritic, batched).

    The critic outputs Vbar(s) itself (linear, unconstrained); at every step t
        target_t = exp(beta r_t + gamma log(relu(Vbar(s_{t+1})) + 1e-15))   (Vbar := 0 at a terminal)
        actor:  loss  -gamma^t  sign |beta| (target_t - Vbar(s_t)) log pi(a_t|s_t)
        critic: loss   gamma^t (target_t - Vbar(s_t))^2
    (sign = -1 for beta < 0 on a task with negative rewards, else +1); at beta = 0 the usual TD
    actor-critic. The gradients are literal (unit 0): nothing here can overflow for the betas used.
    """

    variant = "authors"
    # Vbar stored for a terminal s_{t+1}: their code multiplies by 0, so log Vbar(terminal) = log 1e-15.
    # Set it to 1.0 (log Vbar = 0, the value of a return of 0) to ablate exactly that choice.
    terminal_value = 0.0

    def __init__(self, *args, reward_sign: float = 1.0, **kwargs):
        self.reward_sign = float(reward_sign)
        super().__init__(*args, **kwargs)

    def hyperparameters(self) -> Dict[str, object]:
        return {**super().hyperparameters(), "reward_sign": self.reward_sign}

    def _learn(self, r, s1, term, done, any_done):
        K, gamma, beta = self.K, self.gamma, self._beta_np
        x = self._last_obs_t                                          # s_t [K, 1, D]
        actor_params, critic_params = self.actor.detached_params(), self.critic.detached_params()
        h_a, logits = self.actor.forward_detached(x, actor_params)
        h_c, value = self.critic.forward_detached(x, critic_params)
        _, new_value = self.critic.forward_detached(s1, critic_params)
        value = value.reshape(K).numpy()
        new_value = np.where(term, self.terminal_value, new_value.reshape(K).numpy())
        with np.errstate(divide="ignore"):
            risk_target = np.exp(beta * r + gamma * np.log(AUTHORS_TERMINAL_FLOOR + np.maximum(new_value, 0.0)))
        advantage = np.where(beta != 0, risk_target, r + gamma * new_value) - value
        sign = np.where((self.reward_sign < 0) & (beta < 0), -1.0, 1.0)
        advantage_actor = np.where(beta != 0, sign * np.abs(beta) * advantage, advantage)
        discount = gamma ** self._t.astype(np.float64)                 # gamma^t
        ga = self._log_pi_grad(x, h_a, logits.squeeze(1), torch.from_numpy(self._last_action),
                               discount * advantage_actor, actor_params)
        gc = self.critic.backward(x, h_c, torch.from_numpy(-2.0 * discount * advantage).reshape(K, 1, 1),
                                  critic_params)
        zero = np.zeros(K)
        self.actor_opt.step_rows([ga], None, zero)
        self.critic_opt.step_rows([gc], None, zero)
        self._last_update = {"actor": (None, ga), "critic": (None, gc), "units": {"actor": zero, "critic": zero}}
        self._last_delta = advantage
        return np.ones(K, dtype=bool)


AUTHORS_TERMINAL_FLOOR = 1e-15   # their log(1e-15 + relu(Vbar)): log Vbar(terminal) = -34.5
VARIANTS = ("paper", "authors")  # r_ac: "paper" = Alg. 2 as derived here, "authors" = their released update

_CLASSES: Dict[str, Type[BatchedAgents]] = {"r_reinforce": RReinforce, "reinforce_baseline": ReinforceBaseline, "r_ac": RActorCritic}


def canonical_algorithm(name: str) -> str:
    key = str(name).strip().lower()
    if key not in _ALIASES:
        raise ValueError(f"unknown algorithm {name!r}; choose one of {ALGORITHMS}")
    return _ALIASES[key]


def make_agents(algorithm: str, obs_size: int, num_actions: int, hidden: int = 16, *,
                beta: ArrayLike = 0.0, gamma: float = 0.99, lr_actor: ArrayLike = 1e-3,
                lr_critic: ArrayLike = 1e-3, seed: ArrayLike = 0,
                num_agents: Optional[int] = None, weight_form: str = "alg1",
                variant: str = "paper", reward_sign: float = 1.0,
                critic_hidden: Optional[int] = None, lr_decay_episodes: float = 0.0) -> BatchedAgents:
    """K batched agents of one algorithm; per-agent arguments are scalars (broadcast) or length-K.

    weight_form ("alg1" | "centred") is R-REINFORCE's weight (see weights.py); the other
    algorithms have no such choice and refuse a non-default value.
    variant ("paper" | "authors") is R-AC's update: Alg. 2 (default) or the authors' released
    code; reward_sign (+1 CartPole, -1 Acrobot) is needed by the latter only.
    """
    cls = _CLASSES[canonical_algorithm(algorithm)]
    extra: Dict[str, Any] = {}
    if issubclass(cls, RReinforce):
        extra["weight_form"] = weight_form
    elif weight_form != "alg1":
        raise ValueError(f"weight_form applies to r_reinforce only, not {algorithm!r}")
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
    if variant == "authors":
        if cls is not RActorCritic:
            raise ValueError(f"variant 'authors' applies to r_ac only, not {algorithm!r}")
        cls, extra["reward_sign"] = AuthorsActorCritic, reward_sign
    return cls(obs_size, num_actions, hidden, beta=beta, gamma=gamma, lr_actor=lr_actor,
               lr_critic=lr_critic, seed=seed, num_agents=num_agents, critic_hidden=critic_hidden,
               lr_decay_episodes=lr_decay_episodes, **extra)
