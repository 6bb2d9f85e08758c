"""Test-wide setup.

DDS must stay on this machine: discovery is limited to localhost and every test session gets
a private ROS_DOMAIN_ID *before* anything imports rclpy (child processes inherit both).
The pure cores are imported straight from src/ so their tests need no colcon build.
"""
import os
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
# A domain id of our own, never the user's (0-101 are valid with the default port mapping);
# the pid spreads concurrent test sessions on one machine over different domains.
os.environ["ROS_DOMAIN_ID"] = os.environ.get("RSRL_TEST_DOMAIN_ID", str(60 + os.getpid() % 40))

for pkg in ("rsrl_common", "rsrl_env_node", "rsrl_agent_node", "rsrl_eval_node", "rsrl_bringup"):
    path = str(REPO / "src" / pkg)
    if path not in sys.path:
        sys.path.insert(0, path)
