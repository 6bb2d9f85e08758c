"""Topic and service names of the rsrl graph.

All names are relative, so a whole graph runs under a namespace
(`--ros-args -r __ns:=/run1` puts every topic under /run1/...).
"""
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

ENV_STEP = "env/step"              # rsrl_msgs/msg/EnvStep, env -> agent, evaluator
ACTION = "agent/action"            # rsrl_msgs/msg/Action, agent -> env, evaluator
EPISODE_SUMMARY = "agent/episode"  # rsrl_msgs/msg/EpisodeSummary, agent -> evaluator
AGENT_METRICS = "agent/metrics"    # rsrl_msgs/msg/AgentMetrics, agent -> evaluator (every metrics_every updates)
RISK_REPORT = "eval/risk_report"   # rsrl_msgs/msg/RiskReport, evaluator -> anyone
RESET_SERVICE = "env/reset"        # rsrl_msgs/srv/Reset, served by the env node
JOINT_STATES = "joint_states"      # sensor_msgs/msg/JointState, env -> anyone (the ROS convention)

# What subscribers use: reliable, keep-last 1000. A KEEP_LAST reader acknowledges a sample when
# DDS delivers it to its queue, so a reader that falls behind (a live view, a test's listener)
# loses its own oldest samples but never slows the loop down.
STREAM_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                        history=HistoryPolicy.KEEP_LAST)
# What the env and agent publish step, action and summary with: reliable, keep-last 5,000. A
# reliable KEEP_LAST writer overwrites the oldest sample once `depth` samples are unacknowledged
# by some reader, so the depth is how far the recorder may fall behind the loop before it loses
# messages: 5,000 steps is 10-30 s of a lockstep loop on a starved 2-core machine, and the
# recorder catches up once it gets the CPU (bench/bench_recording.py --hog 2). It must not be
# slower than the loop for long: the env and agent in one process (rsrl_bringup env_agent) run
# ~5,000 steps/s, and the recorder keeps up since it encodes with rsrl_common.cdr (bag_writer). Not deeper: with depth 10,000 (above Fast DDS's default
# max_samples of 5,000, our guess at the cause) an agent's last summaries did not reach a test's
# listener. KEEP_ALL would make a lagging recorder hold the loop back instead, but a recorder
# killed with SIGKILL then stalls the loop until DDS times it out (Fast DDS lease: 20 s), and a
# full writer makes publish() fail after 100 ms; not chosen.
STREAM_PUBLISH_QOS = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE,
                                history=HistoryPolicy.KEEP_LAST)
