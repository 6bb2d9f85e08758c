# Risk metrics of evaluation returns, one row per value of a physical parameter (the pole length
# unless parameter_name says otherwise), published by the evaluator.

# stamp: when the report was computed.
std_msgs/Header header

# Algorithm and beta of the agent whose episodes were evaluated (from EpisodeSummary).
string algorithm
float64 beta

# Tail levels a at which every row reports VaR_a and CVaR_a (e.g. [0.1, 0.9]).
float64[] alphas

# One row per value of parameter_name, sorted by that value.
RiskRow[] rows

# The physical parameter the rows are keyed by, as EpisodeSummary.parameter_names names it
# (e.g. "pole_length", or Pendulum's "m" in a sweep_parameter:=m sweep), and its SI unit from
# the env kind's spec (rsrl_common.env_spec; "" when dimensionless or not known). Added after
# the first release: an empty parameter_name (an older publisher) means "pole_length".
string parameter_name
string parameter_unit
