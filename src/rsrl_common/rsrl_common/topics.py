"""Topic and service names of the rsrl graph.

All names are relative, so a whole graph runs under a namespace
(`--ros-args -r __ns:=/run1` puts every topic under /run1/...).
"""
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

ENV_STEP = "env/step"              # rsrl_msgs/msg/EnvStep, env -> agent, evaluator
ACTION = "agent/action"            # rsrl_msgs/msg/Action, agent -> env, evaluator
EPISODE_SUMMARY = "agent/episode"  # rsrl_msgs/msg/EpisodeSummary, agent -> evaluator
RISK_REPORT = "eval/risk_report"   # rsrl_msgs/msg/RiskReport, evaluator -> anyone
RESET_SERVICE = "env/reset"        # rsrl_msgs/srv/Reset, served by the env node

# Reliable, keep-last: in lockstep every step message must arrive; a deep queue (1000 steps,
# about half a second of a lockstep loop) lets a recorder that is briefly busy (fsyncing a
# finished episode) catch up without the writer overwriting samples it has not delivered.
STREAM_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                        history=HistoryPolicy.KEEP_LAST)
