"""`RosEnv`: one environment of an rsrl env node as a `gymnasium.Env` (registered as rsrl/<Kind>-v1).

    import gymnasium as gym, rsrl_gym
    env = gym.make("rsrl/CartPole-v1", start_node=True)              # an env node in this process
    env = gym.make("rsrl/CartPole-v1", namespace="/run1")            # a running `env_node` under /run1
    obs, info = env.reset(seed=0)    # through env/reset; info["episode_seed"] is the episode's seed
    obs, reward, terminated, truncated, info = env.step(1)           # one lockstep round trip
    env.close()                      # stops the env node it started

Seeding is the env node's, the rule every rsrl evaluation uses (docs/reproducibility.md): each
episode has its own seed, drawn from the stream that `reset(seed=s)` restarts, and reported as
reset()'s `info["episode_seed"]`; the episode is gymnasium's CartPole-v1 (Acrobot-v1) after
`reset(seed=info["episode_seed"])` with the same actions, number for number. So an episode is
reproduced from its seed alone, however many episodes came before it.

Continuous kinds (`rsrl/Pendulum-v1`, `rsrl/InvertedPendulum-v5`, ...) have gymnasium's Box
spaces; step() sends the action as float32 (`Action.action_values`), clipped by the env node.

`info` holds the env node's `run_id`, the `step`, `pole_length` (m; kinds that have one) and
`parameters`, {name: value} of every physical parameter in force for this episode (it changes
at the next reset after a `ros2 param set /rsrl_env pole_mass ...`); reset()'s info also the `episode` id and the
`episode_seed` (not step()'s: gymnasium's checker wants the same seed and actions to give the same step info). A reset without a seed right after an episode ended
answers the final step (the env node's own autoreset: one round trip); any other reset goes
through the `env/reset` service. The episode's step limit is the env node's `max_episode_steps`
(for a node you start: `node_parameters={"max_episode_steps": 200}`); `gym.make(...,
max_episode_steps=N)` adds gymnasium's TimeLimit on top, as for any environment.
"""
from __future__ import annotations

from typing import Any, Dict, Optional

import gymnasium as gym
import numpy as np

from rsrl_common.env_spec import env_spec

from .link import EnvLink


def gymnasium_spaces(kind: str):
    """(observation space, action space) of gymnasium's own environment of this kind (Discrete
    actions for CartPole/Acrobot, Box for Pendulum and the MuJoCo tasks)."""
    from gymnasium.envs.classic_control import AcrobotEnv, CartPoleEnv, PendulumEnv
    spec = env_spec(kind)
    classic = {"CartPole": CartPoleEnv, "Acrobot": AcrobotEnv, "Pendulum": PendulumEnv}
    reference = classic[spec.kind]() if spec.kind in classic else gym.make(spec.gym_id).unwrapped
    try:
        return reference.observation_space, reference.action_space
    finally:
        reference.close()


def step_info(msg: Dict, i: int = 0) -> Dict[str, Any]:
    """run_id, step, pole_length (kinds that have one) and `parameters`: {name: value} of every
    physical parameter in force in this episode (EnvStep.parameter_names / parameter_values)."""
    info = {"run_id": msg["run_id"], "step": int(msg["step"][i])}
    pole_length = float(msg["pole_length"][i])
    if pole_length == pole_length:   # NaN: a kind without a pole length (the MuJoCo tasks)
        info["pole_length"] = pole_length
    names = msg.get("parameter_names", [])
    if names:
        row = np.asarray(msg["parameter_values"]).reshape(-1, len(names))[i]
        info["parameters"] = dict(zip(names, row.tolist()))
    return info


def reset_info(msg: Dict, i: int = 0) -> Dict[str, Any]:
    """step_info, the episode id ((run_id, 0, episode) is the episode's key in the evaluator's bags)
    and the episode's seed (its initial state is gymnasium's reset(seed=episode_seed))."""
    return {**step_info(msg, i), "episode": int(msg["episode"][i]), "episode_seed": int(msg["episode_seed"][i])}


class RosEnv(gym.Env):
    """An env node's environment over ROS topics, lockstep (the env node needs num_envs = 1).

    env: "CartPole" or "Acrobot"; namespace: the env node's namespace ("/run1");
    start_node: False (use a running node), True (start one in this process, spun with this
    environment's client under one executor) or "process" (start `env_node` as a child process);
    node_parameters: the started node's parameters (seed, max_episode_steps, pole_length,
    length_convention, pole_length_range, ...); timeout: seconds a step or reset may wait for the
    env node before EnvNodeError; startup_timeout: seconds to wait for the env node to appear;
    executor: 'events' or 'single' (rclpy's executors).
    """

    metadata: Dict[str, Any] = {"render_modes": []}

    def __init__(self, env: str = "CartPole", namespace: str = "", start_node=False,
                 node_parameters: Optional[Dict] = None, timeout: float = 5.0, startup_timeout: float = 30.0,
                 executor: str = "events",
                 render_mode: Optional[str] = None):
        if render_mode is not None:
            raise ValueError(f"rsrl environments do not render (render_mode {render_mode!r}); "
                             "watch them with `rsrl watch` or replay their bags with `rsrl replay`")
        self.kind = env_spec(env).kind
        self.continuous = env_spec(env).continuous_actions
        self.observation_space, self.action_space = gymnasium_spaces(self.kind)
        self._link: Optional[EnvLink] = None
        self._link = EnvLink(self.kind, 1, namespace, start_node, node_parameters, timeout, startup_timeout, executor)
        self._current: Optional[Dict] = None   # the env node's newest message we act on

    @property
    def link(self) -> EnvLink:
        if self._link is None or self._link._closed:
            raise gym.error.ClosedEnvironmentError("the environment is closed")
        return self._link

    def _observation(self, msg: Dict) -> np.ndarray:
        # float32 (classic kinds) or float64 (MuJoCo) on the node, float64 on the wire: converting
        # back gives the node's numbers exactly
        return np.asarray(msg["observation"], dtype=self.observation_space.dtype).reshape(self.observation_space.shape)

    def reset(self, *, seed: Optional[int] = None, options: Optional[Dict] = None):
        super().reset(seed=seed)
        current = self._current
        if seed is None and current is not None and (current["terminated"][0] or current["truncated"][0]):
            msg = self.link.step(current, self.link.null_actions(), what="the answer to an episode's end")
        else:
            msg = self.link.reset(seed)
        self._current = msg
        return self._observation(msg), reset_info(msg)

    def step(self, action):
        current = self._current
        if current is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        if current["terminated"][0] or current["truncated"][0]:
            raise gym.error.ResetNeeded("the episode has ended: call reset() before step()")
        if self.continuous:
            # as gymnasium's own environments: any finite action of the right shape, clipped to
            # the bounds by the env node; sent as float32 (Action.action_values)
            values = np.asarray(action, dtype=np.float32)
            if values.shape != self.action_space.shape or not np.isfinite(values).all():
                raise gym.error.InvalidAction(f"action {action!r} is not a finite array of shape "
                                              f"{self.action_space.shape} ({self.action_space})")
            msg = self.link.step(current, values[None])
        else:
            if not self.action_space.contains(action):
                raise gym.error.InvalidAction(f"action {action!r} is not in {self.action_space}")
            msg = self.link.step(current, np.array([int(action)], dtype=np.int64))
        self._current = msg
        return (self._observation(msg), float(msg["reward"][0]), bool(msg["terminated"][0]),
                bool(msg["truncated"][0]), step_info(msg))

    def close(self):
        if self._link is not None:
            self._link.close()
        super().close()
