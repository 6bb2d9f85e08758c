"""Other people's policies for the policy node (pure core: no rclpy).

A policy is named by one string, the policy node's `policy` parameter:
- `sb3:ALGO:/path/model.zip`: a Stable-Baselines3 (or sb3-contrib) model, ALGO its class
  (PPO, A2C, DQN, ...), loaded with ALGO.load(path, device="cpu");
- `torchscript:/path/model.pt`: a TorchScript module mapping observations float32 [n, D] to
  action logits [n, A];
- `python:module:function`: function(observations float64 [n, D]) returning action
  probabilities [n, A] (rows summing to 1) or integer actions [n].
Deterministic mode takes the most probable action (SB3: predict(deterministic=True)); sampled
mode draws from the policy's action probabilities by the rule of the rsrl agent's frozen policy
(docs/reproducibility.md): the action at step t of the episode whose seed is EnvStep.episode_seed
uses uniform number t of protocol.episode_stream(policy seed, episode seed), with the same
inverse-CDF rule as the rsrl agent's choose_actions.
A policy that gives only actions (DQN, a python function returning actions) acts the same in both modes.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from .algorithms.rng import choose_actions
from .protocol import episode_stream, episode_uniforms

KINDS = ("sb3", "torchscript", "python")


class PolicyError(ValueError):
    """A policy string that cannot be parsed or loaded, or a policy whose output is unusable."""


# --- loading --------------------------------------------------------------------------------
@dataclass
class Policy:
    """What the node needs of a policy: a label and one or both of probs(obs) / actions(obs)."""

    label: str                                            # EpisodeSummary.algorithm, e.g. "sb3_ppo"
    probs: Optional[Callable[[np.ndarray], np.ndarray]]   # observations [n, D] -> probabilities [n, A]
    greedy: Callable[[np.ndarray], np.ndarray]            # observations [n, D] -> actions int64 [n]
    num_actions: int

    @property
    def samples(self) -> bool:
        return self.probs is not None

    def act(self, observations: np.ndarray, uniforms: np.ndarray, deterministic: bool) -> np.ndarray:
        """Actions int64 [n] for observations [n, D]; uniforms [n] are used in sampled mode."""
        if deterministic or self.probs is None:
            actions = np.asarray(self.greedy(observations)).astype(np.int64).reshape(-1)
        else:
            actions = choose_actions(self._checked_probs(self.probs(observations), len(observations)), uniforms)
        if actions.shape != (len(observations),) or actions.min() < 0 or actions.max() >= self.num_actions:
            raise PolicyError(f"{self.label} gave actions {actions.tolist()} for {len(observations)} "
                              f"observations; expected {len(observations)} integers in [0, {self.num_actions})")
        return actions

    def _checked_probs(self, probs, n: int) -> np.ndarray:
        p = np.asarray(probs, dtype=np.float64)
        if p.shape != (n, self.num_actions) or not np.isfinite(p).all() or (p < 0).any() \
                or not np.allclose(p.sum(axis=1), 1.0, atol=1e-5):
            raise PolicyError(f"{self.label} gave action probabilities of shape {p.shape} that are not "
                              f"{n} rows of {self.num_actions} non-negative numbers summing to 1")
        return p


def parse(spec: str):
    """'sb3:PPO:/p.zip' -> ('sb3', 'PPO', '/p.zip'); 'torchscript:/p.pt' -> ('torchscript', '', '/p.pt');
    'python:mod:fn' -> ('python', 'mod', 'fn'). PolicyError says what is wrong."""
    kind, _, rest = spec.partition(":")
    if kind not in KINDS or not rest:
        raise PolicyError(f"policy {spec!r}: expected sb3:ALGO:/path/model.zip, torchscript:/path/model.pt "
                          "or python:module:function")
    if kind == "torchscript":
        return kind, "", rest
    first, _, second = rest.partition(":")
    if not first or not second:
        raise PolicyError(f"policy {spec!r}: expected {kind}:" + ("ALGO:/path/model.zip" if kind == "sb3"
                                                                  else "module:function"))
    return kind, first, second


def load(spec: str, observation_size: int, num_actions: int) -> Policy:
    """The Policy a `policy` parameter names (PolicyError if it cannot be loaded)."""
    kind, first, second = parse(spec)
    if kind == "sb3":
        return _load_sb3(first, second, observation_size, num_actions)
    if kind == "torchscript":
        return _load_torchscript(second, observation_size, num_actions)
    return _load_python(first, second, num_actions)


def _load_sb3(algo: str, path: str, observation_size: int, num_actions: int) -> Policy:
    import torch
    model_class = None
    for package in ("stable_baselines3", "sb3_contrib"):
        try:
            model_class = getattr(importlib.import_module(package), algo, None)
        except ImportError:
            continue
        if model_class is not None:
            break
    if model_class is None:
        raise PolicyError(f"sb3:{algo}: no such algorithm in stable_baselines3 (or sb3_contrib)")
    try:
        model = model_class.load(path, device="cpu")
    except (OSError, ValueError, KeyError) as e:
        raise PolicyError(f"sb3:{algo}:{path}: cannot load ({e})") from None
    shape, n = model.observation_space.shape, getattr(model.action_space, "n", None)
    if shape != (observation_size,) or n != num_actions:
        raise PolicyError(f"sb3:{algo}:{path}: the model acts on observations {shape} with {n} actions; "
                          f"this environment has ({observation_size},) and {num_actions}")

    def greedy(obs):
        return model.predict(obs.astype(np.float32), deterministic=True)[0]

    probs = None
    if hasattr(model.policy, "get_distribution"):   # actor-critic policies (PPO, A2C, ...)
        def probs(obs):
            with torch.no_grad():
                tensor, _ = model.policy.obs_to_tensor(obs.astype(np.float32))
                return model.policy.get_distribution(tensor).distribution.probs.numpy().astype(np.float64)
    return Policy(f"sb3_{algo.lower()}", probs, greedy, num_actions)


def _load_torchscript(path: str, observation_size: int, num_actions: int) -> Policy:
    import torch
    try:
        module = torch.jit.load(path, map_location="cpu")
    except (OSError, RuntimeError, ValueError) as e:
        raise PolicyError(f"torchscript:{path}: cannot load ({e})") from None
    module.eval()

    def logits(obs):
        with torch.no_grad():
            out = module(torch.as_tensor(obs, dtype=torch.float32))
        out = out.numpy().astype(np.float64)
        if out.shape != (len(obs), num_actions):
            raise PolicyError(f"torchscript:{path}: gave an output of shape {out.shape} for {len(obs)} "
                              f"observations; expected action logits ({len(obs)}, {num_actions})")
        return out

    def probs(obs):
        z = logits(obs)
        z = np.exp(z - z.max(axis=1, keepdims=True))
        return z / z.sum(axis=1, keepdims=True)

    def greedy(obs):
        return logits(obs).argmax(axis=1)

    logits(np.zeros((1, observation_size)))   # fail now, not at the first step, if it does not fit
    return Policy("torchscript", probs, greedy, num_actions)


def _load_python(module_name: str, function_name: str, num_actions: int) -> Policy:
    try:
        function = getattr(importlib.import_module(module_name), function_name)
    except (ImportError, AttributeError) as e:
        raise PolicyError(f"python:{module_name}:{function_name}: cannot import ({e})") from None
    if not callable(function):
        raise PolicyError(f"python:{module_name}:{function_name} is not callable")
    label = f"python_{function_name}"
    state = {"probabilities": None}   # decided by the first output: probabilities or actions

    def output(obs):
        out = np.asarray(function(np.asarray(obs, dtype=np.float64)))
        if state["probabilities"] is None:
            state["probabilities"] = out.ndim == 2
        return out

    def greedy(obs):
        out = output(obs)
        return out.argmax(axis=1) if out.ndim == 2 else out

    def probs(obs):
        out = output(obs)
        if out.ndim != 2:   # actions only: sampled mode acts with them as they are
            one_hot = np.zeros((len(obs), num_actions))
            one_hot[np.arange(len(obs)), out.astype(np.int64)] = 1.0
            return one_hot
        return out

    return Policy(label, probs, greedy, num_actions)


class FrozenExternalPolicy:
    """protocol.FrozenPolicy's part for OnlineAgent's eval mode, for a policy of external_policy.

    Environment i's draw at step t of the episode with seed e is uniform number t of
    protocol.episode_stream(seed, e): the rsrl agent's frozen policy's rule, so an episode's actions
    depend on (policy seed, episode seed) and its observations only."""

    def __init__(self, policy, seed: int, deterministic: bool):
        self.policy, self.seed, self.deterministic = policy, int(seed), bool(deterministic)

    def set_greedy(self, greedy: bool) -> None:
        self.deterministic = bool(greedy)

    def act_many(self, env_ids, observations: np.ndarray, episode_seeds=None, steps=None) -> np.ndarray:
        n = len(env_ids)
        uniforms = np.zeros(n)
        if not self.deterministic and self.policy.samples:
            seeds = np.zeros(n, dtype=np.uint64) if episode_seeds is None else episode_seeds
            at = np.zeros(n, dtype=np.int64) if steps is None else steps
            uniforms = episode_uniforms(episode_stream(self.seed, seeds), at)
        return self.policy.act(np.asarray(observations, dtype=np.float64), uniforms, self.deterministic)
