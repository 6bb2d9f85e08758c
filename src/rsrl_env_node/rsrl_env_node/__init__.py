"""rsrl environment package. The modules here are the ROS-free core (no rclpy import):
``cartpole`` and ``acrobot`` hold the vectorised physics, ``vector_env`` the common API."""
from .vector_env import (
    DEFAULT_MAX_EPISODE_STEPS,
    LENGTH_CONVENTIONS,
    PAPER_MAX_EPISODE_STEPS,
    VectorEnv,
    check_pole_length,
    make_vector_env,
    pole_length_range,
)

__all__ = [
    "DEFAULT_MAX_EPISODE_STEPS",
    "LENGTH_CONVENTIONS",
    "PAPER_MAX_EPISODE_STEPS",
    "VectorEnv",
    "check_pole_length",
    "make_vector_env",
    "pole_length_range",
]
