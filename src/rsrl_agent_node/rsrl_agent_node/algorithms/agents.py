"""R-REINFORCE (Alg. 1), REINFORCE with a learned baseline, and R-AC (Alg. 2), batched over K agents.

One implementation of the maths for every K (the ROS node uses K = 1, sweeps use K = 64): agent
k owns its seed, beta, alpha (lr_actor) and alpha_bar (lr_critic); all agents share the
algorithm, obs size, action count, hidden width h and gamma, and step together.

Each update is a loss and autograd: the K agents' networks are rows of [K, P] parameter tensors
(policy.BatchedMLP), the loss of the batch is the sum of the K agents' losses, one
torch.autograd.grad gives every agent its own gradient, and BatchedAdam (torch.optim.Adam's update
with a learning rate and a step count per agent) steps. Each algorithm's `update` reads top to
bottom against reference.py and the paper; weights.py derives the weights (phi_beta, 1/beta
vs 1/|beta|, the dropped beta^2) and the log domain that keeps e^{beta R} finite.

Online interface (identical for a ROS topic loop and a local gymnasium loop):
    agents = make_agents("r_ac", obs_size, num_actions, hidden, beta=[...], gamma=0.99,
                         lr_actor=[...], lr_critic=[...], seed=[...])   # scalars broadcast to K
    a = agents.act(obs)                                   # obs [K, D] -> int64 [K]
                                                          # (continuous: float64 [K, d], clipped)
    agents.observe(reward, next_obs, terminated, truncated)   # [K], [K, D], [K] bool, [K] bool
    agents.metrics, agents.updates                        # the last update's diagnostics, per agent
After a done (terminated or truncated) the next act() starts a new episode for that agent (t = 0);
next_obs at a done is the *final* observation of the episode (used to bootstrap a truncation).

Continuous actions: make_agents(..., num_actions=0, action_low=[...], action_high=[...]) gives
every algorithm a diagonal Gaussian policy (distributions.py: learnt state-independent log std,
the update on the log-probability of the unclipped sample, the env given the clipped action).

A new algorithm is a file of this package with a @register("name") class (registry.py,
docs/adding_an_algorithm.md).
"""
from __future__ import annotations

import functools
import math
import operator
from dataclasses import dataclass
from typing import Any, Callable, Dict, List, Optional, Sequence, Union

import numpy as np
import torch

from .batched_adam import BatchedAdam
from .distributions import action_distribution
from .policy import BatchedMLP
from .registry import algorithm_class, canonical_algorithm, register
from .rng import choose_actions, mixed_seeds, uniform_block
from .weights import (
    WEIGHT_FORMS,
    authors_reinforce_log_weights,
    authors_reinforce_weights,
    gamma_powers,
    log_abs_phi,
    log_domain_shift,
    r_reinforce_log_weights,
    r_reinforce_weights,
    reward_to_go_prefix,
)

FORMAT = "rsrl-agents-v1"

ArrayLike = Union[float, int, Sequence[float], np.ndarray, torch.Tensor]

# The training diagnostics of every agent's most recent update (see BatchedAgents.metrics).
METRIC_NAMES = ("actor_loss", "critic_loss", "td_error_abs", "entropy", "actor_grad_norm", "critic_grad_norm",
                "log_weight_min", "log_weight_max", "lr_actor", "lr_critic")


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
    """A tensor's values as a numpy array (a copy), anything else as given."""
    return x.detach().cpu().numpy().copy() if isinstance(x, torch.Tensor) else x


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


class _Metrics:
    """The last update's diagnostics per agent, computed only when read.

    An update records a closure over tensors it made anyway (losses, log-probabilities, gradients,
    weights) and the rows it updated; nothing is reduced or converted until someone reads
    `metrics`. owner[k] is the record of agent k's latest update: a record no agent owns any more
    is dropped at the next clean-up, so at most about 2 K records are ever kept.
    """

    def __init__(self, K: int):
        self.K = K
        self.values = {name: np.full(K, np.nan) for name in METRIC_NAMES}
        self.records: Dict[int, tuple] = {}
        self.owner = np.full(K, -1)
        self.next_id = 0

    def record(self, rows: Optional[torch.Tensor], compute: Callable[[], Dict[str, Any]]) -> None:
        """rows: the updated agents (None: all); compute() -> {metric: [n] values} for those rows."""
        if rows is None:
            self.records.clear()
            self.owner[:] = self.next_id
        else:
            self.owner[rows.numpy()] = self.next_id
            if len(self.records) >= 2 * self.K:
                alive = set(np.unique(self.owner).tolist())
                self.records = {i: r for i, r in self.records.items() if i in alive}
        self.records[self.next_id] = (rows, compute)
        self.next_id += 1

    def read(self) -> Dict[str, np.ndarray]:
        for i, (rows, compute) in self.records.items():
            chosen = self.owner[rows.numpy() if rows is not None else slice(None)] == i
            if not chosen.any():
                continue
            target = (np.arange(self.K) if rows is None else rows.numpy())[chosen]
            for name, value in compute().items():
                value = value.detach().numpy() if torch.is_tensor(value) else np.asarray(value)
                self.values[name][target] = value[chosen]
        self.records.clear()       # folded into values
        return {name: v.copy() for name, v in self.values.items()}


def _masked_mean(x: torch.Tensor, valid: Optional[torch.Tensor]) -> torch.Tensor:
    """Mean over the last axis of x [n, T] (only where valid)."""
    if valid is None:
        return x.mean(dim=-1)
    return torch.where(valid, x, torch.zeros_like(x)).sum(dim=-1) / valid.sum(dim=-1)


def _log_weight_range(log_w: torch.Tensor, valid: Optional[torch.Tensor]):
    if valid is not None:
        lo = torch.where(valid, log_w, torch.full_like(log_w, math.inf)).amin(dim=-1)
        hi = torch.where(valid, log_w, torch.full_like(log_w, -math.inf)).amax(dim=-1)
        return lo, hi
    return log_w.amin(dim=-1), log_w.amax(dim=-1)


class BatchedAgents:
    """Common part: the actor pi(a|s; theta), sampling, episode bookkeeping, counters, metrics.

    A subclass sets `algorithm` (through @register), `has_critic`, and implements _learn (called
    by observe with the step's reward, next observation and done flags).
    """

    algorithm = "base"
    variant = "paper"
    has_critic = False
    # True: every observe() updates every agent (R-AC); False: updates at episode ends only, batched
    # over the agents whose episodes end together (the Ray sweep keeps such groups whole)
    updates_every_step = False
    # optional make_agents parameters of this algorithm beyond the common ones, with their defaults
    extra_parameters: Dict[str, Any] = {}

    rng_counter = _snapshot("rng_counter", "int64 [K]: uniforms drawn so far (sampling state)")
    t = _snapshot("t", "int64 [K]: step index within the current episode")
    pending = _snapshot("pending", "bool [K]: act() called, observe() due")
    last_obs = _snapshot("last_obs", "float64 [K, D]: s_t of the last act()")
    last_action = _snapshot("last_action", "int64 [K] (continuous: float64 [K, d], unclipped): a_t of the last act()")
    episode_return = _snapshot("episode_return", "float64 [K]: undiscounted return so far")
    episodes_completed = _snapshot("episodes_completed", "int64 [K]")
    updates_done = _snapshot("updates_done", "int64 [K]")
    steps_done = _snapshot("steps_done", "int64 [K]")
    last_episode_return = _snapshot("last_episode_return", "float64 [K]: NaN before the first episode end")
    last_episode_length = _snapshot("last_episode_length", "int64 [K]: steps of the last finished episode")
    frozen = _snapshot("frozen", "bool [K]: stop_learning() froze this agent")

    @classmethod
    def optional_parameters(cls) -> Dict[str, Any]:
        """The optional make_agents parameters this algorithm uses, with their defaults."""
        critic = {"lr_critic": 1e-3, "critic_hidden": None} if cls.has_critic else {}
        # "variant" for an algorithm with variants (its class, or one of its variant classes) only:
        # a subclass registered as an algorithm of its own does not inherit it
        variant = {"variant": "paper"} if "variants" in cls.__dict__ or cls.variant != "paper" else {}
        return {**critic, **variant, **cls.extra_parameters}

    def __init__(self, obs_size: int, num_actions: int, hidden: int = 16, beta: ArrayLike = 0.0,
                 gamma: float = 0.99, lr_actor: ArrayLike = 1e-3, lr_critic: ArrayLike = 1e-3,
                 seed: ArrayLike = 0, num_agents: Optional[int] = None, critic_hidden: Optional[int] = None,
                 lr_decay_episodes: float = 0.0, action_low: Optional[Sequence[float]] = None,
                 action_high: Optional[Sequence[float]] = None):
        K = num_agents or max(_length(beta), _length(lr_actor), _length(lr_critic), _length(seed))
        if not 0.0 < float(gamma) <= 1.0:
            raise ValueError(f"gamma must be in (0, 1], got {gamma}")
        # pi(.|s): softmax over num_actions, or a Gaussian over len(action_low) dimensions
        self.policy = action_distribution(num_actions, action_low, action_high)
        self.continuous = self.policy.continuous
        self.K, self.obs_size, self.num_actions, self.hidden = int(K), int(obs_size), self.policy.num_actions, int(hidden)
        self.critic_hidden = int(hidden if critic_hidden is None else critic_hidden)
        # step sizes alpha_n = alpha / (1 + n / tau) after n training episodes (0: constant): the
        # decreasing steps of stochastic approximation, which Alg. 2's convergence argument assumes
        self.lr_decay_episodes = float(lr_decay_episodes)
        if not (math.isfinite(self.lr_decay_episodes) and self.lr_decay_episodes >= 0):
            raise ValueError(f"lr_decay_episodes must be >= 0 (0 = constant step sizes), got {lr_decay_episodes}")
        self.gamma = float(gamma)
        self.log_gamma = math.log(self.gamma)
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
        self._beta_np = self.beta.numpy().copy()
        # Agent k draws its initial weights from its own generator, actor first then critic,
        # exactly as a K = 1 agent with seed_k would.
        gens = [torch.Generator().manual_seed(int(s)) for s in self.seed.tolist()]
        self.actor = BatchedMLP(obs_size, hidden, self.policy.out_size, gens, log_std=self.policy.log_std_init)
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
        self._last_action = np.zeros((K,) + self.policy.action_shape, dtype=self.policy.action_dtype)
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
        self._metrics = _Metrics(self.K)
        self._last_grads: Dict[str, torch.Tensor] = {}           # the last update's loss gradients
        self._state_changed()

    def _state_changed(self) -> None:
        """Episode state was set from outside (load_state_dict, a property): redo derived caches."""
        self._uniforms: Optional[np.ndarray] = None           # pre-drawn block, refilled on demand
        self._uniform_pos = _UNIFORM_BLOCK
        self._t_bound = int(self._t.max())                    # an upper bound of t.max()
        self._last_obs_t = torch.from_numpy(self._last_obs.reshape(self.K, 1, self.obs_size))
        self._logits: Optional[torch.Tensor] = None          # act()'s actor forward, for a per-step update
        self._log_std = self.actor._acting_params[4].numpy()[:, 0] if self.continuous else None   # [K, d] view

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
                "lr_decay_episodes": self.lr_decay_episodes,
                **({"action_low": self.policy.low.tolist(), "action_high": self.policy.high.tolist()}
                   if self.continuous else {}),
                **{name: getattr(self, name) for name in self.extra_parameters if name != "variant"}}

    def stop_learning(self, mask) -> None:
        """Freeze the agents in mask [K] for good: their step sizes become 0, so their parameters
        never change again (the authors' stop-learning rule; see stop_rule.py). They keep acting."""
        self._frozen |= np.asarray(_np(mask), dtype=bool).reshape(self.K)
        self._apply_step_sizes()

    def _apply_step_sizes(self) -> None:
        """The optimisers' step sizes from alpha, alpha_bar, the decay schedule and the frozen mask.
        New tensors, not in-place writes: a recorded metric keeps the lr of its own update."""
        factor = torch.from_numpy(np.where(self._frozen, 0.0, 1.0))
        if self.lr_decay_episodes > 0:
            factor = factor / (1.0 + torch.from_numpy(self._episodes_completed) / self.lr_decay_episodes)
        self.actor_opt.lr = self.lr_actor * factor
        if self.has_critic:
            self.critic_opt.lr = self.lr_critic * factor

    # ------------------------------------------------------------------ diagnostics
    @property
    def metrics(self) -> Dict[str, np.ndarray]:
        """Each agent's most recent update: {name: float64 [K]} for every name of METRIC_NAMES (NaN
        where it does not apply or before the agent's first update). Computed when read."""
        return self._metrics.read()

    @property
    def updates(self) -> np.ndarray:
        """int64 [K]: updates made per agent (metrics[...][k] are refreshed exactly when it grows)."""
        return self._updates_done.copy()

    @property
    def last_grads(self) -> Dict[str, List[torch.Tensor]]:
        """The last update's loss gradients (descent direction) as [W1, b1, W2, b2] per network,
        [K, ...] each (zero for agents that did not update)."""
        return {net: getattr(self, net).unflatten(g) for net, g in self._last_grads.items()}

    def _descend(self, losses: Dict[str, torch.Tensor], mask: Optional[torch.Tensor] = None) -> Dict[str, torch.Tensor]:
        """One Adam step per network on the sum over agents of its per-agent losses ([n] each).

        The agents' parameters are separate rows, so the gradient of the sum is each agent's own.
        losses: {"actor": [n], "critic": [n]}; mask [K] bool: the agents that update (None: all).
        Returns the gradients {net: [K, P]}.
        """
        networks = {net: getattr(self, net) for net in losses}
        total = functools.reduce(operator.add, [loss.sum() for loss in losses.values()])
        layer_grads = iter(torch.autograd.grad(total, [p for mlp in networks.values() for p in mlp.layers]))
        grads = {net: mlp.flat_grad([next(layer_grads) for _ in mlp.layers]) for net, mlp in networks.items()}
        for net in networks:
            getattr(self, net + "_opt").step([grads[net]], mask)
        self._last_grads = grads
        return grads

    def _log_pi(self, out: torch.Tensor, actions: torch.Tensor, rows: Optional[torch.Tensor] = None):
        """log pi(a|s; theta) and H(pi(.|s; theta)), both differentiable, from the actor's output
        `out` [n, ..., A or d] at the taken actions [n, ...] (agents `rows`, None: all)."""
        if not self.continuous:
            return self.policy.log_prob_entropy(out, actions)
        log_std = self.actor.log_std if rows is None else self.actor.log_std[rows]   # [n, 1, d]
        if out.dim() == 2:
            log_std = log_std.squeeze(1)
        return self.policy.log_prob_entropy(out, actions, log_std)

    # ------------------------------------------------------------------ acting
    def _obs(self, obs):
        """obs [K, D] -> (numpy [K, D], torch [K, 1, D] on the same memory), checked finite."""
        # a copy: the caller may reuse/mutate its array before observe() (s_t must not change)
        x = np.array(_np(obs), dtype=np.float64).reshape(self.K, self.obs_size)
        if not np.isfinite(x).all():
            raise ValueError("observation contains inf/NaN")
        return x, torch.from_numpy(x.reshape(self.K, 1, self.obs_size))

    def probs(self, obs) -> torch.Tensor:
        """pi(.|s) [K, A] for obs [K, D] (a discrete policy)."""
        if self.continuous:
            raise TypeError("a Gaussian policy has no action probabilities: see mean_and_log_std()")
        return torch.softmax(self.actor.forward_acting(self._obs(obs)[1]), dim=-1).squeeze(1)

    def _next_uniforms(self) -> np.ndarray:
        if self._uniform_pos == _UNIFORM_BLOCK:
            self._uniforms = uniform_block(self._mixed_seed, self._rng_counter, _UNIFORM_BLOCK)
            self._uniform_pos = 0
        assert self._uniforms is not None
        u = self._uniforms[:, self._uniform_pos]
        self._uniform_pos += 1
        self._rng_counter += 1
        return u

    def mean_and_log_std(self, obs):
        """A Gaussian policy's mu_theta(s) and log sigma, float64 [K, d] each, for obs [K, D]."""
        return self.actor.forward_acting(self._obs(obs)[1]).squeeze(1).numpy(), self._log_std.copy()

    def act(self, obs) -> torch.Tensor:
        """a_t ~ pi(.|s_t; theta) for every agent; obs [K, D] -> int64 [K] (continuous: the
        action for the env, float64 [K, d] clipped to the bounds; last_action keeps the sample)."""
        if self.continuous:
            return self._act_continuous(obs)
        x_np, x = self._obs(obs)
        if self._train and self.updates_every_step:
            # the update at observe() needs log pi(.|s_t; theta_t): record this forward pass for it
            self._logits = self.actor(x)
            p = torch.softmax(self._logits.detach(), dim=-1)
        else:
            p = torch.softmax(self.actor.forward_acting(x), dim=-1)
        u = self._next_uniforms()   # drawn in greedy mode too, so the stream position is mode-independent
        a = choose_actions(p.numpy().reshape(self.K, self.num_actions), u, greedy=self.greedy and not self._train)
        self._last_obs, self._last_obs_t = x_np, x
        self._last_action = a
        self._pending[:] = True
        return torch.from_numpy(a)   # shares memory with last_action, as before

    def _act_continuous(self, obs) -> torch.Tensor:
        x_np, x = self._obs(obs)
        if self._train and self.updates_every_step:
            self._logits = self.actor(x)          # the mean, recorded for the per-step update
            mean = self._logits.detach()
        else:
            mean = self.actor.forward_acting(x)
        # one uniform per action dimension, drawn in greedy mode too (as for discrete actions)
        u = np.stack([self._next_uniforms() for _ in range(self.policy.out_size)], axis=1)
        a = self.policy.sample(mean.numpy().reshape(self.K, -1), self._log_std, u,
                               greedy=self.greedy and not self._train)
        self._last_obs, self._last_obs_t = x_np, x
        self._last_action = a
        self._pending[:] = True
        return torch.from_numpy(self.policy.for_env(a))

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
        self._metrics = _Metrics(self.K)      # the diagnostics of updates made before the save are gone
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

    def __init__(self, K: int, D: int, cap: int = 256, action_shape=(), action_dtype=np.int64):
        self.obs = np.zeros((K, cap, D))
        self.act = np.zeros((K, cap) + tuple(action_shape), dtype=action_dtype)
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


@dataclass
class EpisodeBatch:
    """The finished episodes of n agents, padded to the longest (T steps): what an episodic update sees.

    rows:  int64 [n] (None when all K agents finished together); valid: bool [n, T] real steps;
    obs [n, T, D], actions [n, T] (continuous: [n, T, d], the unclipped samples), rewards [n, T],
    R [n, T] the discounted reward-to-go, beta [n, 1], final_obs [n, D] the state after the last
    step; log_pi [n, T] = log pi(a_t|s_t) and
    entropy [n, T] = H(pi(.|s_t)) (both differentiable in theta). The constants also as numpy
    arrays (valid_np, R_np, beta_np), where per-step weights are cheaper to form.
    """
    rows: Optional[torch.Tensor]
    valid: torch.Tensor
    obs: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    R: torch.Tensor
    beta: torch.Tensor
    log_pi: torch.Tensor
    entropy: torch.Tensor
    valid_np: np.ndarray
    R_np: np.ndarray
    beta_np: np.ndarray
    final_obs: Optional[torch.Tensor] = None    # [n, D]: s_T, the observation after the last step


@register("r_reinforce", aliases=("r-reinforce", "rreinforce", "reinforce"))
class RReinforce(BatchedAgents):
    """Risk-sensitive REINFORCE (Alg. 1); beta = 0 is plain REINFORCE. One update per episode.

    Alg. 1 loops over t applying theta += alpha gamma^t (1/beta) e^{beta R_t} grad log pi(a_t|s_t)
    with the episode's fixed trajectory; we apply the sum of those T terms as one Adam step at the
    end of the episode (the usual implementation), with
        weight_t = gamma^t (1/beta) e^{beta R_t}     weight_form "alg1" (default, the paper's), or
        weight_t = gamma^t phi_beta(R_t)             weight_form "centred" (1/beta removed)
    (see weights.py for the difference and the log domain). Agents whose episodes end together
    are updated in one batched pass over their padded episodes; the other agents are not touched.
    A subclass changes the update by overriding actor_loss (see r_reinforce_entropy.py).
    """

    extra_parameters = {"weight_form": "alg1"}
    exponential_weights = True     # the metrics report the range of Alg. 1's weights

    def __init__(self, *args, weight_form: str = "alg1", **kwargs):
        if weight_form not in WEIGHT_FORMS:
            raise ValueError(f"weight_form must be one of {WEIGHT_FORMS}, got {weight_form!r}")
        self.weight_form = weight_form
        super().__init__(*args, **kwargs)
        self.buffer = self._new_buffer()

    def _new_buffer(self, cap: int = 256) -> _EpisodeBuffer:
        return _EpisodeBuffer(self.K, self.obs_size, cap, self.policy.action_shape, self.policy.action_dtype)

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
        self.buffer = self._new_buffer(cap=max(256, T))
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
        idx = np.flatnonzero(done)
        self._update(self._episode_batch(idx, s1[torch.from_numpy(idx), 0]), torch.from_numpy(done.copy()))
        return done.copy()

    def _episode_batch(self, idx: np.ndarray, final_obs: Optional[torch.Tensor] = None) -> EpisodeBatch:
        """The finished episodes of agents idx (t was not yet incremented: length t + 1)."""
        length = self._t[idx] + 1
        T = int(length.max())
        valid = np.arange(T) < length[:, None]
        rewards = self.buffer.rew[idx, :T]
        R = reward_to_go_prefix(rewards, length, self.gamma)          # R_t, the discounted reward-to-go
        rows = None if idx.shape[0] == self.K else torch.from_numpy(idx)
        obs = torch.from_numpy(self.buffer.obs[idx, :T])
        actions = torch.from_numpy(self.buffer.act[idx, :T])
        log_pi, entropy = self._log_pi(self.actor(obs, rows), actions, rows)     # log pi(a_t|s_t), H [n, T]
        beta = self._beta_np[idx][:, None]
        return EpisodeBatch(rows, torch.from_numpy(valid), obs, actions, torch.from_numpy(rewards),
                            torch.from_numpy(R), torch.from_numpy(beta), log_pi, entropy, valid, R, beta, final_obs)

    def actor_loss(self, ep: EpisodeBatch) -> torch.Tensor:
        """Alg. 1 per agent [n]: -sum_t gamma^t w(R_t) log pi(a_t|s_t), w(R) = (1/beta) e^{beta R}."""
        weight = r_reinforce_weights(ep.R_np, ep.valid_np, ep.beta_np, self.gamma, self.weight_form)
        return -(torch.from_numpy(weight) * ep.log_pi).sum(dim=1)

    def log_weights(self, ep: EpisodeBatch) -> torch.Tensor:
        """log|weight_t| of the literal weights [n, T] (the metrics' log_weight_min / max)."""
        return r_reinforce_log_weights(ep.R, ep.beta, self.gamma, self.weight_form)

    def _update(self, ep: EpisodeBatch, mask: torch.Tensor) -> None:
        actor_loss = self.actor_loss(ep)
        grads = self._descend({"actor": actor_loss}, None if ep.rows is None else mask)
        self._record_episode_metrics(ep, {"actor_loss": actor_loss}, grads)

    def _record_episode_metrics(self, ep: EpisodeBatch, losses: Dict[str, torch.Tensor],
                                grads: Dict[str, torch.Tensor], extra: Optional[Callable] = None) -> None:
        lr_actor = self.actor_opt.lr_array
        lr_critic = self.critic_opt.lr_array if self.has_critic else None
        exponential = self.exponential_weights

        def compute() -> Dict[str, Any]:
            rows = slice(None) if ep.rows is None else ep.rows
            out: Dict[str, Any] = {name: loss.detach() for name, loss in losses.items()}
            out["entropy"] = _masked_mean(ep.entropy.detach(), ep.valid)
            lr_rows = slice(None) if ep.rows is None else ep.rows.numpy()
            out["lr_actor"] = lr_actor[lr_rows]
            out["actor_grad_norm"] = grads["actor"][rows].norm(dim=1)
            if "critic" in grads and lr_critic is not None:
                out["critic_grad_norm"] = grads["critic"][rows].norm(dim=1)
                out["lr_critic"] = lr_critic[lr_rows]
            if exponential:
                log_weight = self.log_weights(ep)
                out["log_weight_min"], out["log_weight_max"] = _log_weight_range(log_weight, ep.valid)
            if extra is not None:
                out.update(extra())
            return out

        self._metrics.record(ep.rows, compute)


@register("reinforce_baseline", aliases=("reinforce-baseline", "reinforce_bl"))
class ReinforceBaseline(RReinforce):
    """REINFORCE with a learned state-value baseline (risk-neutral only, beta must be 0).

    Actor weight gamma^t (R_t - V(s_t)) with V detached (a state-dependent baseline, unbiased);
    the critic V is fit at episode end by one Adam step (lr alpha_bar) on the MSE to R_t.
    """

    has_critic = True
    extra_parameters: Dict[str, Any] = {}
    exponential_weights = False

    def _check_beta(self) -> None:
        if bool((self.beta != 0).any()):
            raise ValueError("reinforce_baseline is the risk-neutral baseline method: beta must be 0 "
                             f"(got {self.beta.tolist()}); use r_reinforce for beta != 0")

    def _update(self, ep: EpisodeBatch, mask: torch.Tensor) -> None:
        discount = gamma_powers(self.gamma, ep.R.shape[1])                            # gamma^t
        V = self.critic(ep.obs, ep.rows).squeeze(-1)                                   # V(s_t) [n, T]
        advantage = torch.where(ep.valid, discount * (ep.R - V.detach()), torch.zeros_like(V))
        actor_loss = -(advantage * ep.log_pi).sum(dim=1)
        squared_error = torch.where(ep.valid, (V - ep.R) ** 2, torch.zeros_like(V))
        critic_loss = squared_error.sum(dim=1) / ep.valid.sum(dim=1)                   # mean over t
        grads = self._descend({"actor": actor_loss, "critic": critic_loss}, None if ep.rows is None else mask)
        self._record_episode_metrics(
            ep, {"actor_loss": actor_loss, "critic_loss": critic_loss}, grads,
            extra=lambda: {"td_error_abs": _masked_mean((V.detach() - ep.R).abs(), ep.valid)})


@register("r_ac", aliases=("r-ac", "rac", "oac"))
class RActorCritic(BatchedAgents):
    """Risk-sensitive online actor-critic (Alg. 2); beta = 0 is the risk-neutral OAC of eq. (ac).

    Critic output v_w(s) in reward units, Vbar(s) = exp(beta v(s)). At every step t, with the TD error
        delta_t = r_t + gamma v(s_{t+1}) - v(s_t)     (v(s_{t+1}) := 0 at a true terminal,
                                                         bootstrapped at a truncation; detached)
    and e^{Rhat} - Vbar(s_t) = e^{beta v(s_t)} beta phi_beta(delta_t)   (Rhat = beta r_t + gamma log Vbar(s_{t+1})):
        actor:  theta += alpha     gamma^t (1/beta)(e^{Rhat} - Vbar(s_t)) grad log pi(a_t|s_t)
                       = alpha     gamma^t e^{beta v(s_t)} phi_beta(delta_t) grad log pi(a_t|s_t)
                (1/beta, NOT the printed 1/|beta| -- see weights.py)
        critic: w     += alpha_bar gamma^t (e^{Rhat} - Vbar(s_t)) grad Vbar(s_t) / beta^2
                       = alpha_bar gamma^t e^{2 beta v(s_t)} phi_beta(delta_t) grad v(s_t)
                (Alg. 2's step divided by the constant beta^2)
    Both use theta_t, w_t (the values before this step's updates).
    """

    has_critic = True
    updates_every_step = True
    # Alg. 2 weighs the step at time t by gamma^t (both networks). False drops that factor, as most
    # actor-critic code does: an ablation only (scripts/rac_ablation.py "no_gamma_t"), not Alg. 2.
    discount_updates = True

    def _step_inputs(self, s1: torch.Tensor, term: np.ndarray):
        """H(pi(.|s_t)) [K] and log pi(a_t|s_t) [K], v(s_t) [K] (differentiable), v(s_{t+1}) [K] (detached)."""
        logits = self._logits if self._logits is not None else self.actor(self._last_obs_t)   # act()'s forward
        self._logits = None
        log_pi, entropy = self._log_pi(logits.squeeze(1), torch.from_numpy(self._last_action))
        v = self.critic(torch.cat([self._last_obs_t, s1], dim=1)).squeeze(-1)        # [K, 2]: s_t, s_{t+1}
        return entropy, log_pi, v[:, 0], v[:, 1].detach()

    def _learn(self, r, s1, term, done, any_done):
        beta, gamma = self._beta_np, self.gamma
        entropy, log_pi, v_s, v_next = self._step_inputs(s1, term)
        # the step's constants, in numpy (cheaper than tensor ops on [K] vectors)
        v = v_s.detach().numpy()
        delta = r + gamma * np.where(term, 0.0, v_next.numpy()) - v             # TD error; Vbar(terminal) = 1
        # the weights gamma^t e^{beta v} phi(delta) (actor) and gamma^t e^{2 beta v} phi(delta)
        # (critic), formed as sign(delta) e^{log|weight| - c}: c = 0 (the literal weight) unless
        # float64 cannot hold it (weights.log_domain_shift); phi(delta) has the sign of delta
        log_discount = self._t * (self.log_gamma * self.discount_updates)          # log gamma^t
        log_weights = np.stack([beta * v, 2 * beta * v]) + log_discount + log_abs_phi(delta, beta)   # [2, K]
        with np.errstate(invalid="ignore"):
            c = log_domain_shift(np.where(np.isfinite(log_weights), log_weights, 0.0))
            weights = torch.from_numpy(np.where(delta == 0, 0.0, np.sign(delta) * np.exp(log_weights - c)))
        actor_loss = -weights[0] * log_pi
        critic_loss = -weights[1] * v_s
        grads = self._descend({"actor": actor_loss, "critic": critic_loss})
        self._last_delta = delta
        lr_actor, lr_critic = self.actor_opt.lr_array, self.critic_opt.lr_array

        def compute() -> Dict[str, Any]:
            return {"actor_loss": actor_loss.detach(), "critic_loss": critic_loss.detach(),
                    "td_error_abs": np.abs(delta), "entropy": entropy.detach(),
                    "actor_grad_norm": grads["actor"].norm(dim=1), "critic_grad_norm": grads["critic"].norm(dim=1),
                    "log_weight_min": log_weights.min(axis=0), "log_weight_max": log_weights.max(axis=0),
                    "lr_actor": lr_actor, "lr_critic": lr_critic}

        self._metrics.record(None, compute)
        return np.ones(self.K, dtype=bool)

    @property
    def last_delta(self) -> torch.Tensor:
        """TD errors delta_t [K] of the last update."""
        return torch.tensor(self._last_delta)


class AuthorsActorCritic(RActorCritic):
    """The R-AC update of the authors' released code (reference.AuthorsActorCritic, batched).

    The critic outputs Vbar(s) itself (linear, unconstrained); at every step t
        target_t = exp(beta r_t + gamma log(relu(Vbar(s_{t+1})) + 1e-15))   (Vbar := 0 at a terminal)
        actor:  loss  -gamma^t  sign |beta| (target_t - Vbar(s_t)) log pi(a_t|s_t)
        critic: loss   gamma^t (target_t - Vbar(s_t))^2
    (sign = -1 for beta < 0 on a task with negative rewards, else +1); at beta = 0 the usual TD
    actor-critic. Literal, as in their code (no log domain: their targets stay below e^{beta r}).
    """

    variant = "authors"
    extra_parameters = {"reward_sign": 1.0}
    # Vbar stored for a terminal s_{t+1}: their code multiplies by 0, so log Vbar(terminal) = log 1e-15.
    # Set it to 1.0 (log Vbar = 0, the value of a return of 0) to ablate exactly that choice.
    terminal_value = 0.0

    def __init__(self, *args, reward_sign: float = 1.0, **kwargs):
        self.reward_sign = float(reward_sign)
        super().__init__(*args, **kwargs)

    def _learn(self, r, s1, term, done, any_done):
        beta, gamma = self.beta, self.gamma
        entropy, log_pi, value, new_value = self._step_inputs(s1, term)
        new_value = torch.where(torch.from_numpy(term), torch.full_like(new_value, self.terminal_value), new_value)
        reward = torch.from_numpy(r)
        risk_target = torch.exp(beta * reward + gamma * torch.log(AUTHORS_TERMINAL_FLOOR + torch.relu(new_value)))
        advantage = torch.where(beta != 0, risk_target, reward + gamma * new_value) - value
        sign = -1.0 if self.reward_sign < 0 else 1.0
        scale = torch.where(beta < 0, sign * beta.abs(), beta.abs())
        advantage_actor = torch.where(beta != 0, scale * advantage, advantage).detach()
        discount = torch.from_numpy(gamma ** self._t.astype(np.float64))                # gamma^t
        actor_loss = -discount * log_pi * advantage_actor
        critic_loss = discount * advantage ** 2
        grads = self._descend({"actor": actor_loss, "critic": critic_loss})
        self._last_delta = advantage.detach().numpy().copy()
        lr_actor, lr_critic = self.actor_opt.lr_array, self.critic_opt.lr_array

        def compute() -> Dict[str, Any]:
            return {"actor_loss": actor_loss.detach(), "critic_loss": critic_loss.detach(),
                    "td_error_abs": advantage.detach().abs(), "entropy": entropy.detach(),
                    "actor_grad_norm": grads["actor"].norm(dim=1), "critic_grad_norm": grads["critic"].norm(dim=1),
                    "lr_actor": lr_actor, "lr_critic": lr_critic}

        self._metrics.record(None, compute)
        return np.ones(self.K, dtype=bool)


AUTHORS_TERMINAL_FLOOR = 1e-15   # their log(1e-15 + relu(Vbar)): log Vbar(terminal) = -34.5


class AuthorsReinforce(RReinforce):
    """The REINFORCE update of the authors' released code (reference.AuthorsReinforce, batched).

    Their risk objective 'BETA': at the end of an episode of T steps
        loss = -(1/T) sum_t w_t log pi(a_t|s_t),   w_t = beta e^{beta R_t}   (R_t at beta = 0)
    so beta, not Alg. 1's 1/beta, and no gamma^t; the loss is averaged over the steps, not summed.
    Computed in the log domain like Alg. 1 (weights.py).
    """

    variant = "authors"
    extra_parameters: Dict[str, Any] = {}

    def actor_loss(self, ep: EpisodeBatch) -> torch.Tensor:
        weight = authors_reinforce_weights(ep.R_np, ep.valid_np, ep.beta_np)                # beta e^{beta R_t}
        return -(torch.from_numpy(weight) * ep.log_pi).sum(dim=1) / ep.valid.sum(dim=1)     # mean over t

    def log_weights(self, ep: EpisodeBatch) -> torch.Tensor:
        return authors_reinforce_log_weights(ep.R, ep.beta)


class AuthorsReinforceBaseline(ReinforceBaseline):
    """The authors' REINFORCE with a baseline (reference.AuthorsReinforceBaseline, batched), beta = 0:
        A_t = R_t + gamma V(s_T) - V(s_t)     (V(s_T): the state after the last step, detached,
                                               also at a terminal state, as their code has it)
        actor:  loss -(1/T) sum_t A_t log pi(a_t|s_t)      (A_t detached, no gamma^t)
        critic: loss  (1/T) sum_t A_t^2
    """

    variant = "authors"
    extra_parameters: Dict[str, Any] = {}

    def _update(self, ep: EpisodeBatch, mask: torch.Tensor) -> None:
        assert ep.final_obs is not None, "the authors' baseline needs the state after the last step"
        V = self.critic(ep.obs, ep.rows).squeeze(-1)                                    # V(s_t) [n, T]
        V_after = self.critic(ep.final_obs[:, None, :], ep.rows).reshape(-1, 1).detach()  # V(s_T) [n, 1]
        advantage = torch.where(ep.valid, ep.R + self.gamma * V_after - V, torch.zeros_like(V))
        steps = ep.valid.sum(dim=1)
        actor_loss = -(advantage.detach() * ep.log_pi).sum(dim=1) / steps
        critic_loss = (advantage ** 2).sum(dim=1) / steps
        grads = self._descend({"actor": actor_loss, "critic": critic_loss}, None if ep.rows is None else mask)
        self._record_episode_metrics(
            ep, {"actor_loss": actor_loss, "critic_loss": critic_loss}, grads,
            extra=lambda: {"td_error_abs": _masked_mean(advantage.detach().abs(), ep.valid)})


# variant "paper" is the algorithm as the paper prints it; "authors" the update of their released code
RActorCritic.variants = {"paper": RActorCritic, "authors": AuthorsActorCritic}   # type: ignore[attr-defined]
RReinforce.variants = {"paper": RReinforce, "authors": AuthorsReinforce}   # type: ignore[attr-defined]
ReinforceBaseline.variants = {"paper": ReinforceBaseline, "authors": AuthorsReinforceBaseline}   # type: ignore[attr-defined]
VARIANTS = ("paper", "authors")

# why a parameter does nothing for an algorithm that does not list it
_UNUSED_REASON = {"lr_critic": "it has no critic", "critic_hidden": "it has no critic",
                  "weight_form": "Alg. 1's weight, r_reinforce (variant 'paper') only",
                  "variant": "it chooses between the paper's and the authors' update: r_ac, r_reinforce, "
                             "reinforce_baseline only",
                  "reward_sign": "used by r_ac's variant 'authors' only"}


def parameters_of(algorithm: str, variant: Optional[str] = None) -> Dict[str, Any]:
    """The optional make_agents parameters `algorithm` uses (name -> default)."""
    cls = algorithm_class(algorithm)
    variants = cls.__dict__.get("variants")
    if variant is not None and variants and variant in variants:
        cls = variants[variant]
    return cls.optional_parameters()


def make_agents(algorithm: str, obs_size: int, num_actions: int, hidden: int = 16, *,
                beta: ArrayLike = 0.0, gamma: float = 0.99, lr_actor: ArrayLike = 1e-3,
                seed: ArrayLike = 0, num_agents: Optional[int] = None, lr_decay_episodes: float = 0.0,
                action_low: Optional[Sequence[float]] = None, action_high: Optional[Sequence[float]] = None,
                **options: Any) -> BatchedAgents:
    """K batched agents of one algorithm; per-agent arguments are scalars (broadcast) or length-K.

    options are the algorithm's own parameters (BatchedAgents.optional_parameters): lr_critic and
    critic_hidden (algorithms with a critic), weight_form ("alg1" | "centred", r_reinforce; see
    weights.py), variant ("paper" | "authors", r_ac: Alg. 2 or the authors' released update) and
    reward_sign (+1 CartPole, -1 Acrobot; variant "authors" only), and a registered algorithm's
    extra_parameters. action_low / action_high (with num_actions 0): a continuous action space,
    and a Gaussian policy (distributions.py). A parameter the algorithm does not use is refused (a ValueError that says
    why) unless it is None: a setting that would do nothing is an error, never silently ignored.
    """
    name = canonical_algorithm(algorithm)
    cls = algorithm_class(name)
    variant = options.get("variant")
    variants = cls.__dict__.get("variants")
    if variant is not None and variants:
        if variant not in variants:
            raise ValueError(f"variant must be one of {tuple(variants)}, got {variant!r}")
        cls = variants[variant]
    accepted = cls.optional_parameters()
    unused = [key for key, value in options.items() if value is not None and key not in accepted]
    if unused:
        reasons = "; ".join(f"{key} ({_UNUSED_REASON.get(key, 'not one of its parameters')})" for key in unused)
        raise ValueError(f"{name} does not use {reasons}: the setting would do nothing, leave it out "
                         f"({name}'s own parameters: {', '.join(sorted(accepted)) or 'none'})")
    given = {key: value for key, value in options.items() if value is not None and key != "variant"}
    return cls(obs_size, num_actions, hidden, beta=beta, gamma=gamma, lr_actor=lr_actor, seed=seed,
               num_agents=num_agents, lr_decay_episodes=lr_decay_episodes, action_low=action_low,
               action_high=action_high, **given)
