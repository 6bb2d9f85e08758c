"""`RosVectorEnv`: all num_envs environments of one env node as a `gymnasium.vector.VectorEnv`.

    envs = gym.make_vec("rsrl/CartPole-v1", num_envs=8, start_node=True)

One step() is one lockstep round trip of one EnvStep message with every environment in it.
Autoreset is gymnasium's NEXT_STEP mode, which is what the env node does: the step after an
environment's episode ended ignores its action and returns its first observation of the next
episode (reward 0, terminated and truncated False). reset(seed=s) restarts environment i's
episode seed stream s + i; every episode of environment i is gymnasium's reset(seed=
infos["episode_seed"][i]) with the same actions (the env node's rule, docs/reproducibility.md).
"""
from __future__ import annotations

from typing import Any, Dict, Optional

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from rsrl_common.env_spec import env_spec

from .env import gymnasium_spaces
from .link import EnvLink


class RosVectorEnv(VectorEnv):
    """An env node with num_envs environments over ROS topics; arguments as RosEnv, plus
    num_envs and max_episode_steps (both set on a node this environment starts; for a running
    node they must match its parameters)."""

    metadata: Dict[str, Any] = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, env: str = "CartPole", namespace: str = "", start_node=False,
                 node_parameters: Optional[Dict] = None, timeout: float = 5.0, startup_timeout: float = 30.0,
                 executor: str = "events",
                 max_episode_steps: Optional[int] = None, render_mode: Optional[str] = None):
        if render_mode is not None:
            raise ValueError(f"rsrl environments do not render (render_mode {render_mode!r})")
        self.kind = env_spec(env).kind
        self.num_envs = int(num_envs)
        self.single_observation_space, self.single_action_space = gymnasium_spaces(self.kind)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        params = dict(node_parameters or {})
        if start_node and max_episode_steps is not None:
            params.setdefault("max_episode_steps", int(max_episode_steps))
        self._link: Optional[EnvLink] = None
        self._link = EnvLink(self.kind, self.num_envs, namespace, start_node, params, timeout, startup_timeout, executor)
        self._current: Optional[Dict] = None

    def _observations(self, msg: Dict) -> np.ndarray:
        return np.asarray(msg["observation"], dtype=self.observation_space.dtype).reshape(self.observation_space.shape)

    def _infos(self, msg: Dict) -> Dict[str, Any]:
        present = np.ones(self.num_envs, dtype=bool)
        infos: Dict[str, Any] = {"run_id": np.full(self.num_envs, msg["run_id"], dtype=np.uint64),
                                 "episode": msg["episode"].copy(), "step": msg["step"].copy(),
                                 "pole_length": msg["pole_length"].copy(),
                                 "episode_seed": msg["episode_seed"].copy()}
        for key in list(infos):
            infos[f"_{key}"] = present
        return infos

    def reset(self, *, seed: Optional[int] = None, options: Optional[Dict] = None):
        if isinstance(seed, list | tuple):   # gymnasium allows one seed per environment
            if list(seed) != list(range(seed[0], seed[0] + self.num_envs)):
                raise ValueError("the env node seeds environment i with seed + i: pass one int "
                                 f"(or [s, s + 1, ..., s + {self.num_envs - 1}]), got {seed}")
            seed = seed[0]
        super().reset(seed=seed)
        if self._link is None:
            raise RuntimeError("the environment is closed")
        msg = self._link.reset(seed)
        self._current = msg
        return self._observations(msg), self._infos(msg)

    def step(self, actions):
        if self._current is None:
            raise RuntimeError("call reset() before step()")
        actions = np.asarray(actions)
        assert self._link is not None
        if self._link.continuous:   # floats [num_envs, action size], clipped by the env node
            if actions.shape != self.action_space.shape or not np.isfinite(actions).all():
                raise ValueError(f"actions must be finite, of shape {self.action_space.shape}, got {actions}")
            actions = actions.astype(np.float32)
        elif actions.shape != (self.num_envs,) or not self.action_space.contains(actions.astype(np.int64)):
            raise ValueError(f"actions must be {self.num_envs} integers of {self.single_action_space}, got {actions}")
        else:
            actions = actions.astype(np.int64)
        msg = self._link.step(self._current, actions, what="the actions")
        self._current = msg
        return (self._observations(msg), msg["reward"].copy(), msg["terminated"].copy(), msg["truncated"].copy(),
                self._infos(msg))

    def close_extras(self, **kwargs):
        if self._link is not None:
            self._link.close()
