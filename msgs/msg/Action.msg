# The agent's answer to an EnvStep: one discrete action per environment it acts for.
# Index i of every array belongs to the same environment.

# stamp: wall-clock time at which the action was chosen.
std_msgs/Header header

# Environment each action is for (EnvStep.env_id).
uint32[] env_id

# The (episode, step) of the EnvStep this action answers. In lockstep mode the
# environment applies an action only when these match its current episode and step;
# anything else is stale, duplicated or from the future and is dropped and counted.
uint32[] episode
uint32[] step

# Discrete action index: CartPole 0 = push left, 1 = push right;
# Acrobot 0 = torque -1, 1 = torque 0, 2 = torque +1.
int32[] action

# EnvStep.run_id of the step this action answers.
uint64 run_id
