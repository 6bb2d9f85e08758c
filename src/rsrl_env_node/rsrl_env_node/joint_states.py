"""The environments' state as sensor_msgs/JointState fields (pure numpy, no rclpy).

The env node publishes this on `joint_states` (the ROS convention: `ros2 topic echo
/joint_states`, Foxglove, Rerun and a bag see the plant's joints live). One message holds every
environment of the node: joint names are the environment's own (rsrl_common.env_spec: CartPole
`cart`, `pole`; Acrobot `joint1`, `joint2`; Pendulum `hinge`; MuJoCo tasks their joints), prefixed
`env_<i>/` when the node runs more than one.
- position: CartPole cart position [m] and pole angle [rad]; Acrobot the two link angles [rad];
  Pendulum the angle [rad]; MuJoCo tasks `qpos` (m or rad per joint);
- velocity: their rates [m/s, rad/s];
- effort: what the applied action exerts, force [N] / torque [N m] per joint (0 at step 0);
  continuous kinds: the action clipped to its bounds times EnvSpec.action_effort.
"""
from __future__ import annotations

from typing import List

import numpy as np

from rsrl_common.env_spec import ALL_ENV_SPECS, ENV_SPECS

# which columns of VectorEnv.state are the joints' positions and velocities
_STATE_COLUMNS = {"CartPole": ((0, 2), (1, 3)),    # [x, x_dot, theta, theta_dot]
                  "Acrobot": ((0, 1), (2, 3))}     # [theta1, theta2, dtheta1, dtheta2]


def joint_names(kind: str, num_envs: int) -> List[str]:
    joints = ALL_ENV_SPECS[kind].joints
    if num_envs == 1:
        return list(joints)
    return [f"env_{i}/{joint}" for i in range(num_envs) for joint in joints]


def joint_arrays(kind: str, state: np.ndarray, actions: np.ndarray, at_start: np.ndarray):
    """(position, velocity, effort), each float64 [N * joints], for the physical state [N, 4],
    the actions just applied [N] and which environments are at step 0 (no action yet) [N]."""
    positions, velocities = _STATE_COLUMNS[kind]
    effort_table = np.asarray(ENV_SPECS[kind].action_effort, dtype=np.float64)
    effort = effort_table[np.asarray(actions, dtype=np.int64)]
    effort[np.asarray(at_start, dtype=bool)] = 0.0
    return (state[:, positions].reshape(-1), state[:, velocities].reshape(-1), effort.reshape(-1))


def continuous_joint_arrays(kind: str, position: np.ndarray, velocity: np.ndarray, actions: np.ndarray,
                            at_start: np.ndarray):
    """joint_arrays() of a continuous kind: positions and velocities [N, J] (the env's
    joint_state()), the actions just applied [N, A] and which environments are at step 0 [N]."""
    spec = ALL_ENV_SPECS[kind]
    clipped = np.clip(np.asarray(actions, dtype=np.float64), spec.action_low, spec.action_high)
    effort = clipped @ np.asarray(spec.action_effort, dtype=np.float64)
    effort[np.asarray(at_start, dtype=bool)] = 0.0
    return (np.asarray(position, dtype=np.float64).reshape(-1), np.asarray(velocity, dtype=np.float64).reshape(-1),
            effort.reshape(-1))
