# Published by the agent when an episode it took part in ends.

# stamp: wall-clock time at which the episode ended.
std_msgs/Header header

# Environment and episode (EnvStep.env_id, EnvStep.episode) that ended.
uint32 env_id
uint32 episode

# "train" (the agent was learning) or "eval" (frozen policy).
string mode

# Undiscounted return: the sum of the rewards of the episode.
float64 episode_return

# Discounted return sum_t gamma^t r_t with the agent's gamma.
float64 discounted_return

# Number of actions applied in the episode.
uint32 length

# True if the episode ended in a terminal state, false if it was truncated.
bool terminated

# Pole length the episode ran with [m] (EnvStep.pole_length; NaN for kinds without one).
float64 pole_length

# The physical parameters the episode ran with (EnvStep.parameter_names, and the episode's row
# of EnvStep.parameter_values): parameter_values[j] is the value of parameter_names[j] in SI
# units. Empty when the publisher does not know them.
string[] parameter_names
float64[] parameter_values

# Learning algorithm of the agent: "r_reinforce", "reinforce_baseline" or "r_ac".
string algorithm

# Risk parameter beta of the exponential criterion (0 = risk-neutral,
# < 0 risk-averse, > 0 risk-seeking).
float64 beta

# Number of training episodes the agent had completed when this episode ended
# (counts across restarts from a checkpoint).
uint32 training_episodes

# EnvStep.run_id of the episode's steps: (run_id, env_id, episode) is the episode's key.
uint64 run_id
