"""Child process of test_interfaces.py: publishes every sample message on its own topic
(relative names) until interrupted, and serves the Reset service echoing the request."""
import sys
from pathlib import Path

import rclpy
from rclpy.executors import ExternalShutdownException

sys.path.insert(0, str(Path(__file__).resolve().parent))
from interface_samples import SAMPLES  # noqa: E402

from rsrl_msgs.srv import Reset  # noqa: E402


def main():
    rclpy.init()
    node = rclpy.create_node("interface_publisher")
    publishers = {topic: (node.create_publisher(cls, topic, 10), make)
                  for topic, (cls, make) in SAMPLES.items()}

    def publish_all():
        for publisher, make in publishers.values():
            publisher.publish(make())

    def reset(request, response):
        response.success = request.use_seed
        response.message = f"seed {request.seed}"
        response.episode = 12
        return response

    node.create_service(Reset, "reset", reset)
    node.create_timer(0.05, publish_all)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
