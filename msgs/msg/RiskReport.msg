# Risk metrics of evaluation returns, one row per pole length, published by the evaluator.

# stamp: when the report was computed.
std_msgs/Header header

# Algorithm and beta of the agent whose episodes were evaluated (from EpisodeSummary).
string algorithm
float64 beta

# Tail levels a at which every row reports VaR_a and CVaR_a (e.g. [0.1, 0.9]).
float64[] alphas

# One row per pole length, sorted by pole length.
RiskRow[] rows
