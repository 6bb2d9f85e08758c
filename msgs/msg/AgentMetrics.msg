# What happened inside one update of the learning agent: published by the agent node on
# `agent/metrics` after every `metrics_every`-th update (0: never). An update is one learning
# step of the algorithm: R-AC (r_ac) updates at every training step, the REINFORCE family
# (r_reinforce, reinforce_baseline) once at the end of each training episode.
#
# Every value is that of the update counted by `updates` (not an average over the updates
# between two messages). NaN means "does not apply to this algorithm" (e.g. critic_loss for
# r_reinforce, which has no critic). Losses are those the update differentiates, so their
# gradients are the ones whose norms are reported.

# stamp: wall-clock time at which the message was published.
std_msgs/Header header

# --- keys: join with EpisodeSummary (agent/episode) and with the agent's parameters ---------
# EnvStep.run_id of the step whose observation triggered the update.
uint64 run_id

# Environment and episode (EnvStep.env_id, EnvStep.episode) the update learnt from:
# (run_id, env_id, episode) is the key of that episode's EpisodeSummary.
uint32 env_id
uint32 episode

# Training episodes the agent had completed right after this update (counts across restarts
# from a checkpoint, like EpisodeSummary.training_episodes). A REINFORCE-family update and
# R-AC's update at an episode's last step carry the count that includes that episode.
uint32 training_episodes

# Updates the agent has made so far, this one included (counts across restarts).
uint64 updates

# Learning algorithm ("r_reinforce", "reinforce_baseline", "r_ac"), the risk parameter beta
# and the seed of the agent (its parameters `algorithm`, `beta`, `seed`).
string algorithm
float64 beta
uint32 seed

# --- the update --------------------------------------------------------------------------
# Actor (policy) loss, the surrogate whose gradient the update descends:
# - r_reinforce:        -sum_t gamma^t w(R_t) log pi(a_t|s_t), w(R) = (1/beta) e^{beta R} (Alg. 1;
#                       weight_form centred: (e^{beta R} - 1)/beta);
# - reinforce_baseline: -sum_t gamma^t (R_t - V(s_t)) log pi(a_t|s_t);
# - r_ac:               -gamma^t e^{beta v(s_t)} phi_beta(delta_t) log pi(a_t|s_t) (Alg. 2).
# Where float64 cannot hold e^{beta R} the weights are scaled down by a common factor (the
# log-domain shift of algorithms/weights.py), and so is the loss.
float64 actor_loss

# Critic loss: reinforce_baseline mean_t (V(s_t) - R_t)^2 [return^2]; r_ac
# -gamma^t e^{2 beta v(s_t)} phi_beta(delta_t) v(s_t), Alg. 2's critic step as a loss; NaN for
# r_reinforce.
float64 critic_loss

# Mean |TD error| over the update's steps [reward units]: r_ac |delta_t| =
# |r_t + gamma v(s_{t+1}) - v(s_t)|; reinforce_baseline the mean |R_t - V(s_t)| of its
# baseline; NaN for r_reinforce.
float64 td_error_abs

# Mean policy entropy -sum_a pi(a|s) log pi(a|s) over the update's states [nats]:
# log(number of actions) for a uniform policy, 0 for a deterministic one.
float64 entropy

# L2 norm of the actor's / critic's gradient of its loss, before the optimizer step
# (critic: NaN for r_reinforce). A norm near 0 with a near-0 entropy is a collapsed policy.
float64 actor_grad_norm
float64 critic_grad_norm

# Range of the exponential weights of the update in the log domain, before any shift: min and
# max of log|w| (r_reinforce: over the episode's steps, w_t = gamma^t w(R_t); r_ac: over the
# step's actor and critic weights gamma^t e^{beta v(s_t)} phi_beta(delta_t) and
# gamma^t e^{2 beta v(s_t)} phi_beta(delta_t)). A wide range means a few steps dominate the
# update. NaN for reinforce_baseline (no exponential weights).
float64 log_weight_min
float64 log_weight_max

# Step sizes in force for this update (Adam's alpha and alpha_bar, after any decay; 0 once
# the agent stopped learning). lr_critic is NaN for r_reinforce.
float64 lr_actor
float64 lr_critic
