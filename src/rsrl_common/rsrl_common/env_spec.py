"""The facts about each environment kind, written once (pure Python, no rclpy).

The env node's physics, its parameter ranges and defaults, the agent's network sizes and the
command line's choices all read them from here.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class EnvSpec:
    kind: str
    observation_size: int
    num_actions: int
    nominal_length: float        # m: CartPole's half-length `length`, Acrobot's LINK_LENGTH_1
    length_range: tuple[float, float]   # m: the pole lengths the physics accepts
    physical_rate_hz: float      # 1 / integration time step
    joints: tuple[str, ...]      # sensor_msgs/JointState names, in order
    action_effort: tuple[tuple[float, ...], ...]   # per action: force [N] / torque [N m] per joint
    # the paper's protocol (the authors' code) for this kind: what `rsrl demo --env KIND` runs
    test_lengths: tuple[float, ...] = ()   # m: the perturbed lengths the frozen policy is tested at
    episode_cap: int = 200                 # steps (gymnasium's own v1 limit is 500)
    hidden: int = 16                       # hidden units of the actor
    lr_actor: float = 0.01                 # R-REINFORCE's learning rate (the authors' best lr)

    def check_length(self, value) -> str | None:
        """None if value is a pole length this kind accepts, else the reason (one phrase)."""
        import math
        low, high = self.length_range
        if isinstance(value, bool) or not isinstance(value, int | float):
            return f"pole length must be a number in metres, got {type(value).__name__} {value!r}"
        if math.isnan(value):
            return "pole length must be a number in metres, got NaN"
        if math.isinf(value):
            return f"pole length must be finite, got {value}"
        if not low <= value <= high:
            return f"pole length {value} m is outside the valid {self.kind} range [{low}, {high}] m"
        return None


ENV_SPECS: dict[str, EnvSpec] = {
    "CartPole": EnvSpec("CartPole", observation_size=4, num_actions=2, nominal_length=0.5,
                        length_range=(0.05, 5.0), physical_rate_hz=50.0,     # tau 0.02 s
                        joints=("cart", "pole"),                             # push left / right, pole free
                        action_effort=((-10.0, 0.0), (10.0, 0.0)),
                        test_lengths=(0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8), hidden=16),
    "Acrobot": EnvSpec("Acrobot", observation_size=6, num_actions=3, nominal_length=1.0,
                       length_range=(0.2, 3.0), physical_rate_hz=5.0,        # dt 0.2 s
                       joints=("joint1", "joint2"),                          # elbow torque, shoulder free
                       action_effort=((0.0, -1.0), (0.0, 0.0), (0.0, 1.0)),
                       test_lengths=(0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3), hidden=64,
                       lr_actor=0.005),   # results/acrobot_reinforce: the lr of its 30-seed sweep
}
ENV_KINDS = tuple(ENV_SPECS)


def env_spec(kind: str) -> EnvSpec:
    if kind not in ENV_SPECS:
        raise ValueError(f"unknown environment kind {kind!r}; expected one of {list(ENV_KINDS)}")
    return ENV_SPECS[kind]
