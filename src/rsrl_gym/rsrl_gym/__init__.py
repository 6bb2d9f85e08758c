"""rsrl_gym: the rsrl env node as a Gymnasium environment, so any Gymnasium agent (Stable-Baselines3,
CleanRL, your own) trains and acts over the ROS graph.

Importing it registers `rsrl/<Kind>-v1` for every environment the env node hosts (CartPole,
Acrobot): `gymnasium.make("rsrl/CartPole-v1", start_node=True)` (one environment, RosEnv) and
`gymnasium.make_vec("rsrl/CartPole-v1", num_envs=8, start_node=True)` (one env node with 8
environments, RosVectorEnv). Importing it does not import rclpy; making an environment does.
Reference: docs/gymnasium.md.
"""
from gymnasium.envs.registration import register, registry

from rsrl_common.env_spec import ENV_KINDS

from .env import RosEnv
from .link import EnvNodeError
from .vector import RosVectorEnv

GYM_IDS = {kind: f"rsrl/{kind}-v1" for kind in ENV_KINDS}
MAX_EPISODE_STEPS = 500   # gymnasium's CartPole-v1 and Acrobot-v1, and the env node's default

for _kind, _id in GYM_IDS.items():
    if _id not in registry:
        register(id=_id, entry_point="rsrl_gym.env:RosEnv", vector_entry_point="rsrl_gym.vector:RosVectorEnv",
                 max_episode_steps=MAX_EPISODE_STEPS, kwargs={"env": _kind})

__all__ = ["EnvNodeError", "GYM_IDS", "RosEnv", "RosVectorEnv"]
