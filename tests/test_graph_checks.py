"""expect_one_publisher against a scripted graph: what a node says when a second env node appears.

The ROS test (test_entry_points) starts real nodes; this one pins the rule itself, including the
moment when DDS already knows the second writer but not yet the name of its node.
"""
from __future__ import annotations

from types import SimpleNamespace

from rsrl_common.graph_checks import UNKNOWN_NODE, expect_one_publisher


class ScriptedGraph:
    """A stand-in for an rclpy node: the graph answers from `publishers`, log lines are kept."""

    def __init__(self):
        self.publishers: list[tuple[str, str]] = [("/", "rsrl_env")]
        self.lines: list[tuple[str, str]] = []
        self.check = None

    def resolve_topic_name(self, topic):
        return "/" + topic

    def get_publishers_info_by_topic(self, topic):
        return [SimpleNamespace(node_namespace=ns, node_name=name) for ns, name in self.publishers]

    def get_logger(self):
        keep = self.lines.append
        return SimpleNamespace(error=lambda text: keep(("error", text)),
                               warning=lambda text: keep(("warning", text)),
                               info=lambda text: keep(("info", text)))

    def create_timer(self, period, callback):
        self.check = callback
        return callback


def test_a_second_publisher_is_reported_once_with_both_node_names():
    graph = ScriptedGraph()
    expect_one_publisher(graph, "env/step", reader="the agent")
    graph.check()
    assert graph.lines == []
    graph.publishers.append(("/", "rsrl_env"))
    graph.check()
    graph.check()
    assert len(graph.lines) == 1
    level, text = graph.lines[0]
    assert level == "error" and "/env/step has 2 publishers (/rsrl_env, /rsrl_env): the agent is reading" in text
    graph.publishers.pop()
    graph.check()
    assert graph.lines[-1] == ("info", "/env/step has one publisher again")


def test_a_publisher_whose_node_is_not_yet_discovered_is_named_at_the_next_check():
    graph = ScriptedGraph()
    expect_one_publisher(graph, "env/step")
    graph.publishers.append(("_NODE_NAMESPACE_UNKNOWN_", UNKNOWN_NODE))
    graph.check()
    assert graph.lines == []                      # DDS knows the writer, not yet its node
    graph.publishers[-1] = ("/", "rsrl_env")
    graph.check()
    assert [level for level, _ in graph.lines] == ["warning"]
    assert "(2 publishers: /rsrl_env, /rsrl_env)" in graph.lines[0][1]


def test_a_publisher_that_never_gets_a_name_is_still_reported():
    graph = ScriptedGraph()
    expect_one_publisher(graph, "env/step", reader="the evaluator")
    graph.publishers.append(("_NODE_NAMESPACE_UNKNOWN_", UNKNOWN_NODE))
    graph.check()
    graph.check()
    assert len(graph.lines) == 1
    assert "(/rsrl_env, (a node not yet discovered)): the evaluator is reading" in graph.lines[0][1]
