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

# What subscribers use: reliable, keep-last 1000. A KEEP_LAST reader acknowledges a sample when
# DDS delivers it to its queue, so a reader that falls behind (a live view, a test's listener)
# loses its own oldest samples but never slows the loop down.
STREAM_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                        history=HistoryPolicy.KEEP_LAST)
# What the env and agent publish step, action and summary with: reliable, keep-all. The writer
# keeps every sample until each reliable reader has acknowledged it, so a KEEP_ALL reader -- the
# evaluator's recorder -- that falls behind holds the loop back instead of having samples
# overwritten under it (KEEP_LAST 1000 lost 79 % of a 30,000-message burst to a slow reader here;
# KEEP_ALL none). When the writer's history is full, publish() blocks up to Fast DDS's
# max_blocking_time (100 ms) and then fails: publish with `publish_reliably`, which tries again.
# Compatible with STREAM_QOS subscribers (history is not part of QoS matching).
STREAM_PUBLISH_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                                history=HistoryPolicy.KEEP_ALL)
