# The agent's answer to an EnvStep: one action per environment it acts for, discrete (`action`)
# or continuous (`action_values`), as the environment kind takes them (EnvStep.header.frame_id).
# Index i of every per-environment array belongs to the same environment.

# stamp: wall-clock time at which the action was chosen.
std_msgs/Header header

# Environment each action is for (EnvStep.env_id).
uint32[] env_id

# The (episode, step) of the EnvStep this action answers. In lockstep mode the
# environment applies an action only when these match its current episode and step;
# anything else is stale, duplicated or from the future and is dropped and counted.
uint32[] episode
uint32[] step

# Discrete kinds (CartPole, Acrobot) only: one action index per environment.
# CartPole 0 = push left, 1 = push right; Acrobot 0 = torque -1, 1 = torque 0, 2 = torque +1.
# Empty for continuous kinds, which use action_values.
int32[] action

# Continuous kinds (Pendulum, InvertedPendulum, InvertedDoublePendulum, Hopper) only: the
# actions, row-major [num entries x action size] (rsrl_common.env_spec EnvSpec.action_size:
# Pendulum 1 (torque, N m, in [-2, 2]), InvertedPendulum 1 (in [-3, 3]), InvertedDoublePendulum 1
# (in [-1, 1]), Hopper 3 (in [-1, 1])). The environment clips them to the action bounds, as
# gymnasium does. Empty for discrete kinds, which use `action`.
float32[] action_values

# EnvStep.run_id of the step this action answers.
uint64 run_id
