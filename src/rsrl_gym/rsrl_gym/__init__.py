"""rsrl_gym: the rsrl env node as a Gymnasium environment, so any Gymnasium agent (Stable-Baselines3,
CleanRL, your own) trains and acts over the ROS graph.

Importing it registers `rsrl/<gymnasium id>` for every environment the env node hosts:
`rsrl/CartPole-v1`, `rsrl/Acrobot-v1` (discrete actions), `rsrl/Pendulum-v1`,
`rsrl/InvertedPendulum-v5`, `rsrl/InvertedDoublePendulum-v5`, `rsrl/Hopper-v5` (continuous actions,
gymnasium's Box spaces): `gymnasium.make("rsrl/CartPole-v1", start_node=True)` (one environment, RosEnv) and
`gymnasium.make_vec("rsrl/CartPole-v1", num_envs=8, start_node=True)` (one env node with 8
environments, RosVectorEnv). Importing it does not import rclpy; making an environment does.
Reference: docs/gymnasium.md.
"""
from gymnasium.envs.registration import register, registry

from rsrl_common.env_spec import ALL_ENV_SPECS

from .env import RosEnv
from .link import EnvNodeError
from .vector import RosVectorEnv

GYM_IDS = {kind: f"rsrl/{spec.gym_id}" for kind, spec in ALL_ENV_SPECS.items()}
MAX_EPISODE_STEPS = 500   # gymnasium's CartPole-v1 and Acrobot-v1, and the env node's default

for _kind, _id in GYM_IDS.items():
    if _id not in registry:   # the step limit: gymnasium's registration, also the env node's default
        register(id=_id, entry_point="rsrl_gym.env:RosEnv", vector_entry_point="rsrl_gym.vector:RosVectorEnv",
                 max_episode_steps=ALL_ENV_SPECS[_kind].max_episode_steps, kwargs={"env": _kind})

__all__ = ["EnvNodeError", "GYM_IDS", "RosEnv", "RosVectorEnv"]
