"""Checks on the ROS graph a node runs in: a stream that must have one publisher.

Two env nodes started in one namespace (`ros2 run rsrl_env_node env_node` twice) both publish
`env/step`: an agent then answers two interleaved streams (each env drops the actions meant for
the other, episodes are abandoned half-way) and learns from neither, and an evaluator records
both as one. Nothing in the messages themselves says so early, so each node that publishes or
reads the stream asks the graph, every `period` seconds, how many publishers it has, and says so
loudly once when there is more than one (and again, once, after it was back to one).

    from rsrl_common.graph_checks import expect_one_publisher
    expect_one_publisher(self, ENV_STEP, reader="the agent")      # in the node's __init__
"""
from __future__ import annotations

CHECK_PERIOD = 2.0  # s: discovery on one machine takes well under a second


# What the graph reports for a publisher whose node has not been discovered yet (its DDS writer
# is known a moment before the node's name reaches this participant).
UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"


def publisher_names(node, topic: str) -> list[str]:
    """The fully qualified node names of every publisher of `topic` (resolved in node's namespace)."""
    infos = node.get_publishers_info_by_topic(node.resolve_topic_name(topic))
    return sorted(f"{info.node_namespace.rstrip('/')}/{info.node_name}" for info in infos)


def _named(names: list[str]) -> list[str]:
    return ["(a node not yet discovered)" if UNKNOWN_NODE in name else name for name in names]


def expect_one_publisher(node, topic: str, reader: str = "", period: float = CHECK_PERIOD):
    """Warn once when `topic` has more than one publisher. `reader` names what the node does with
    the stream ("the agent", "the evaluator"); empty for the node that publishes it. Returns the
    timer (the node owns it)."""
    resolved = node.resolve_topic_name(topic)
    state = {"shared": False, "waited": False}

    def check():
        names = publisher_names(node, topic)
        if len(names) > 1 and not state["shared"]:
            if any(UNKNOWN_NODE in name for name in names) and not state["waited"]:
                state["waited"] = True   # say it once the names are known (next check)
                return
            state["shared"], state["waited"] = True, False
            names = _named(names)
            if reader:
                node.get_logger().error(
                    f"{resolved} has {len(names)} publishers ({', '.join(names)}): {reader} is reading "
                    "two interleaved environment streams, and its results mix them. Stop the extra env "
                    "node, or give each graph its own namespace (--ros-args -r __ns:=/run2).")
            else:
                node.get_logger().warning(
                    f"another publisher of {resolved} exists in this namespace ({len(names)} publishers: "
                    f"{', '.join(names)}): an agent here would answer both streams. Stop one, or start "
                    "this env node in a namespace of its own (--ros-args -r __ns:=/run2).")
        elif len(names) <= 1 and state["shared"]:
            state["shared"] = False
            node.get_logger().info(f"{resolved} has one publisher again")

    return node.create_timer(period, check)
