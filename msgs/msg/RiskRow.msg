# Risk metrics of the episode returns at one pole length (one row of a RiskReport).

# Pole length the episodes ran with [m]; NaN when the rows are keyed by another parameter
# (RiskReport.parameter_name).
float64 pole_length

# Number of finished episodes the row is computed over.
uint32 num_episodes

# Sample mean and standard deviation (ddof = 1; 0 for a single episode) of the return.
float64 mean
float64 std

# Value at Risk at each of RiskReport.alphas: the lower alpha-quantile of the return,
# VaR_a = inf{r : P(R <= r) >= a}.
float64[] value_at_risk

# CVaR at each alpha, lower tail (returns are higher-is-better): the mean of the worst
# a-fraction of the returns, with the atom at VaR_a weighted fractionally
# (Acerbi-Tasche), so it is exact when many returns tie at the episode cap.
float64[] cvar

# The paper's plug-in estimator E[R | R <= VaR_a] at each alpha (eq. cvar of the paper);
# differs from cvar when returns tie at VaR_a.
float64[] cvar_conditional_mean

# The episodes this row is computed over, element by element (EpisodeSummary.run_id, .env_id,
# .episode): with
# them anyone reading the bag recomputes exactly this row (the evaluator records every eval
# episode, but a sweep counts only the episodes that ran with each level's length). Empty when
# the publisher does not say.
uint32[] counted_env_id
uint32[] counted_episode
uint64[] counted_run_id

# The value of RiskReport.parameter_name the row's episodes ran with, in
# RiskReport.parameter_unit (equal to pole_length when the parameter is pole_length). Added after
# the first release: 0 from an older publisher (read pole_length then).
float64 parameter_value
