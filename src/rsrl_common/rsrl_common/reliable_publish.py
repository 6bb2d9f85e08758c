"""Publish on a KEEP_ALL reliable topic without losing the message when the writer is full.

With topics.STREAM_PUBLISH_QOS the DDS writer keeps each sample until every reliable reader has
acknowledged it. When a KEEP_ALL reader (the recorder) lags so far that the writer's history is
full, rmw blocks publish() for max_blocking_time (Fast DDS: 100 ms) and then raises RCLError
("cannot publish data") -- the message is not sent. Trying again until it goes through turns
that into back-pressure: the publishing node waits for the recorder, nothing is lost. A stop
request still gets through: Ctrl-C raises KeyboardInterrupt between the attempts, and a
context that has been shut down ends the loop with the error.
"""
from __future__ import annotations

import time

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

WARN_AFTER_S = 1.0  # a wait longer than this is logged (once per wait)


def publish_reliably(publisher, msg, logger=None, context=None) -> int:
    """publisher.publish(msg), retried while the writer is full; returns the number of retries."""
    retries = 0
    started = None
    warned = False
    while True:
        try:
            publisher.publish(msg)
            return retries
        except _rclpy.RCLError:
            if context is not None and not context.ok():
                raise
            retries += 1
            started = started or time.monotonic()
            if logger is not None and not warned and time.monotonic() - started > WARN_AFTER_S:
                warned = True
                logger.warning(
                    f"publishing on {publisher.topic_name} waits for a reliable reader that is "
                    f"behind (a recorder on a busy CPU, or a reader that died and is not yet "
                    f"timed out); retrying until it takes the message")
