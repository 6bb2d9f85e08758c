"""DDS stays on this machine, and separate graphs stay separate.

The capture opens a raw AF_PACKET socket per interface (root, as tests run here and in CI) and
counts RTPS datagrams (the DDS wire protocol: UDP payload starting with b"RTPS"). On loopback it
must see the graph's traffic — proof the capture works — and on every other interface none.
"""
from __future__ import annotations

import os
import time

import pytest
from packet_capture import FrameCapture, up_interfaces
from ros_support import spinning_node, start_node, wait_for

pytestmark = pytest.mark.ros

def _rtps_payload(frame: bytes, cooked: bool) -> bool:
    """True if the frame carries a UDP datagram whose payload starts with RTPS (IPv4 or IPv6)."""
    offset = 0 if cooked else 14  # loopback frames also carry a (zero) Ethernet header
    if len(frame) < offset + 20:
        return False
    version = frame[offset] >> 4
    if version == 4:
        ihl = (frame[offset] & 0x0F) * 4
        if frame[offset + 9] != 17:  # UDP
            return False
        udp = offset + ihl
    elif version == 6:
        if frame[offset + 6] != 17:
            return False
        udp = offset + 40
    else:
        return False
    return frame[udp + 8: udp + 12] == b"RTPS"


@pytest.mark.skipif(os.geteuid() != 0, reason="raw packet capture needs root")
def test_graph_traffic_stays_on_loopback(tmp_path):
    captures = {name: FrameCapture(name, lambda frame: _rtps_payload(frame, cooked=False)) for name in up_interfaces()}
    assert "lo" in captures
    env_proc = start_node("rsrl_env_node", "env_node", tmp_path, ros_args=["-p", "max_episode_steps:=20"])
    received = []
    try:
        with spinning_node("confined_agent") as node:
            from rsrl_common.topics import STREAM_QOS
            from rsrl_msgs.msg import Action, EnvStep

            publisher = node.create_publisher(Action, "agent/action", STREAM_QOS)

            def answer(msg):
                received.append(msg)
                publisher.publish(Action(env_id=[0], episode=[msg.episode[0]], step=[msg.step[0]], action=[1]))

            node.create_subscription(EnvStep, "env/step", answer, STREAM_QOS)
            wait_for(lambda: len(received) > 200, 60, "200 steps over DDS", process=env_proc)
            time.sleep(1.0)  # discovery announcements continue periodically
    finally:
        env_proc.interrupt()
        for capture in captures.values():
            capture.close()
    counts = {name: c.count for name, c in captures.items()}
    assert counts["lo"] > 200, counts  # the capture does see DDS traffic where it flows
    leaked = {name: n for name, n in counts.items() if name != "lo" and n > 0}
    assert not leaked, f"RTPS packets left loopback: {leaked} (ROS_AUTOMATIC_DISCOVERY_RANGE=" \
                       f"{os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')})"


def _received_anything(tmp_path, node_env: dict, listener_namespace: str, node_args=()):
    from rsrl_common.topics import STREAM_QOS
    from rsrl_msgs.msg import EnvStep

    env_proc = start_node("rsrl_env_node", "env_node", tmp_path, ros_args=list(node_args), env=node_env)
    got = []
    try:
        with spinning_node("other_graph", namespace=listener_namespace) as node:
            node.create_subscription(EnvStep, "env/step", got.append, STREAM_QOS)
            wait_for(lambda: "publishing" in env_proc.output, 30, "env start", process=env_proc)
            time.sleep(3.0)  # a resend every second: three chances to be heard
    finally:
        env_proc.interrupt()
    return len(got)


def test_graphs_in_different_domains_do_not_see_each_other(tmp_path):
    from rsrl_common.dds_domain import claim_free_domain

    other = claim_free_domain()  # a second quiet domain, so that only our own env node can be heard
    try:
        assert _received_anything(tmp_path, {"ROS_DOMAIN_ID": str(other.domain)}, "") == 0
    finally:
        other.release()
    # Control: the same setup in the same domain is heard.
    assert _received_anything(tmp_path, {}, "") > 0


def test_graphs_in_different_namespaces_do_not_see_each_other(tmp_path):
    assert _received_anything(tmp_path, {}, "/graph_b", node_args=["-r", "__ns:=/graph_a"]) == 0
    assert _received_anything(tmp_path, {}, "/graph_a", node_args=["-r", "__ns:=/graph_a"]) > 0
