"""rsrl evaluator: risk metrics and MCAP recording cores (no rclpy here), plus the node.

Submodules (import them directly; this package imports nothing on purpose):

* ``risk_metrics``  -- mean/std, VaR, CVaR (Acerbi-Tasche), the paper's E[R | R <= VaR],
  entropic risk, percentile bootstrap, ``risk_summary``.
* ``ros2_schemas``  -- ros2msg schema text from the .msg files (repo ``msgs/`` or an install).
* ``bag_writer``    -- ``BagWriter``: crash-safe MCAP recording of EnvStep/Action/
  EpisodeSummary/RiskReport plus a JointState per environment for Rerun.
* ``bag_reader``    -- ``read_bag`` (also truncated bags) and ``recover_bag``.
* ``report``        -- the risk report files (CSV, JSON, Markdown).
* ``recorder``, ``reporter``, ``sweep_driver``, ``env_services`` -- what the node does, in plain
  Python: record the streams, report per pole length, drive a sweep through the env's services.
* ``node``          -- ``eval_node``: the rclpy node over those parts.
"""
