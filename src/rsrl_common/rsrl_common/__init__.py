"""What the rsrl nodes share: topic names, QoS, and declared-parameter helpers (rclpy only here)."""
