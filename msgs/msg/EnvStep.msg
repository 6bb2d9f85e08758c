# What the environment node publishes after every reset and every step, for all of its
# environments at once. Index i of every per-environment array belongs to environment i;
# with num_envs = 1 (the usual case) every array has one element.
#
# A reset is published as step = 0 with reward = 0 and both flags false: it carries the
# first observation of a new episode, which the agent answers with an action for step 0.

# stamp: wall-clock time at which this step was computed.
# frame_id: the environment kind: "CartPole", "Acrobot" (discrete actions), "Pendulum",
# "InvertedPendulum", "InvertedDoublePendulum" or "Hopper" (continuous actions).
std_msgs/Header header

# Which environment of the node each entry is (0 .. num_envs - 1). Used with `episode`
# as the key of an episode by the agent and the evaluator.
uint32[] env_id

# Episode counter of each environment: 0 for the first episode after the node starts,
# +1 on every reset (including resets requested through the reset service).
uint32[] episode

# Steps taken so far in the episode: 0 for the observation right after reset,
# t after the t-th action was applied.
uint32[] step

# Length D of one observation (CartPole 4, Acrobot 6, Pendulum 3, InvertedPendulum 4,
# InvertedDoublePendulum 9, Hopper 11).
uint32 observation_size

# Observations, row-major [num_envs x observation_size].
# CartPole: cart position [m], cart velocity [m/s], pole angle [rad], pole angular velocity [rad/s].
# Acrobot: cos(theta1), sin(theta1), cos(theta2), sin(theta2), dtheta1 [rad/s], dtheta2 [rad/s].
# Pendulum: cos(theta), sin(theta), dtheta [rad/s]. MuJoCo tasks: gymnasium's v5 observation.
float64[] observation

# Reward received for the transition that led to this observation (0 at step 0).
float64[] reward

# True when the episode ended in a terminal state of the MDP (pole fell, goal reached):
# there is no future reward after it.
bool[] terminated

# True when the episode was cut by the step limit (max_episode_steps) without reaching a
# terminal state: learning should bootstrap from this observation.
bool[] truncated

# Seed of each environment's current episode (the same in every message of the episode). The
# episode's initial state is gymnasium's `reset(seed=episode_seed)`, so an episode is reproduced
# from this number, its pole length and its actions (docs/reproducibility.md). Environment i
# draws its episode seeds from a stream of stream seed `seed + i` (the env node's `seed`
# parameter, or after an `env/reset` with `use_seed`, that request's `seed`): episode k after the
# stream was seeded (k = 0 for the episode the seeding starts) gets the stream seed itself for
# k = 0 (so reset with seed s is gymnasium's reset(seed=s)) and, for k >= 1,
# numpy SeedSequence(seed + i, spawn_key=(k,)).generate_state(1, uint64)[0] >> 1.
# A policy that samples (the agent's frozen policy) seeds its sampler per episode from its own
# seed and this one, so the episode's actions depend on those two numbers only.
uint64[] episode_seed

# Pole length in force for this episode [m]: CartPole's half pole length `length`
# (nominal 0.5), Acrobot's first link LINK_LENGTH_1 (nominal 1.0), Pendulum's rod length `l`.
# NaN for kinds without a pole length (the MuJoCo tasks): see parameter_names/parameter_values.
float64[] pole_length

# Every kind: the physical parameters in force in each environment's current episode (they
# change only at an environment's reset, like pole_length). parameter_names: the names, the
# same for every environment (rsrl_common.env_spec, e.g. CartPole "pole_length"; Pendulum "m",
# "l", "g"; InvertedPendulum "pole_mass", "cart_mass", "gravity", "damping", "friction"), in SI
# units (EnvSpec.parameter(name).unit). parameter_values: row-major
# [num_envs x len(parameter_names)]: row i is environment i's values, in the order of the names.
string[] parameter_names
float64[] parameter_values

# The run this step belongs to: a random nonzero 64-bit id the environment node draws when it
# starts, and the wall-clock time of that start. Episode counters restart at 0 with every run,
# so (run_id, env_id, episode) is the key of an episode across restarts of the node.
uint64 run_id
builtin_interfaces/Time run_started
