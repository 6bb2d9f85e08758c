"""DDS stays on this machine, and separate graphs stay separate.

The capture opens a raw AF_PACKET socket per interface (root, as tests run here and in CI) and
counts RTPS datagrams (the DDS wire protocol: UDP payload starting with b"RTPS"). On loopback it
must see the graph's traffic — proof the capture works — and on every other interface none.
"""
from __future__ import annotations

import os
import random
import re
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest
from packet_capture import FrameCapture, up_interfaces
from ros_support import Process, spinning_node, start_node, wait_for

pytestmark = pytest.mark.ros

def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_python_module(args: list[str], tmp_path, env: dict) -> Process:
    return Process([sys.executable, "-m", *args], tmp_path / f"{args[-1]}.log", env={**os.environ, **env})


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


# ----------------------------------------------------------------------------- a spawned viewer
# What a Rerun viewer would send off the machine starts with a DNS query (or a TLS ClientHello,
# whose server name is plain text) for one of these: usage analytics (tel.rerun.io), the update
# check (api.github.com), the welcome screen's examples (app.rerun.io and others under rerun.io).
VIEWER_HOSTS = (b"\x05rerun\x02io", b"\x06github\x03com", b"rerun.io", b"github.com")


def _names_a_viewer_host(frame: bytes) -> bool:
    return any(host in frame for host in VIEWER_HOSTS)


def _tcp_port(frame: bytes, port: int) -> bool:
    """An IPv4 TCP frame on loopback (zero Ethernet header) to or from `port`."""
    if len(frame) < 14 + 24 or frame[14] >> 4 != 4 or frame[14 + 9] != 6:
        return False
    tcp = 14 + (frame[14] & 0x0F) * 4
    return port in (int.from_bytes(frame[tcp:tcp + 2], "big"), int.from_bytes(frame[tcp + 2:tcp + 4], "big"))


def test_the_host_matcher_sees_a_dns_query_for_the_viewers_hosts():
    query = bytes(14 + 28) + b"\x12\x34\x01\x00\x00\x01\x00\x00\x00\x00\x00\x00\x03tel\x05rerun\x02io\x00\x00\x01\x00\x01"
    assert _names_a_viewer_host(query)
    assert _names_a_viewer_host(b"...\x00\x0eapi.github.com...")   # a TLS server name
    assert not _names_a_viewer_host(query.replace(b"rerun", b"rsrlx"))


def _off_loopback_calls(strace_log: str) -> list[str]:
    """The connect/send calls in an strace log whose address is not loopback (IPv4 or IPv6)."""
    calls = []
    for line in strace_log.splitlines():
        for address in re.findall(r'inet_addr\("([^"]+)"\)|inet_pton\(AF_INET6, "([^"]+)"', line):
            ip = address[0] or address[1]
            if not (ip.startswith("127.") or ip in ("::1", "::") or ip.startswith("::ffff:127.")):
                calls.append(line.strip())
    return calls


@pytest.mark.skipif(os.geteuid() != 0, reason="raw packet capture needs root")
@pytest.mark.skipif(shutil.which("Xvfb") is None or shutil.which("strace") is None
                    or not Path("/usr/share/vulkan/icd.d/lvp_icd.x86_64.json").exists(),
                    reason="needs Xvfb, strace and Mesa's Vulkan driver "
                           "(apt-get install xvfb strace mesa-vulkan-drivers)")
def test_a_viewer_started_by_rsrl_watch_sends_nothing_off_loopback(tmp_path):
    """`rsrl watch` spawns the native viewer (on a virtual display) under the tests' quiet viewer
    config (conftest: analytics, update check and welcome screen off) and draws a running env
    node. The capture sees the viewer's gRPC traffic on loopback; strace, wrapped around the viewer
    (RERUN_CLI_PATH), sees every address it connects or sends to: none off loopback. Frames
    naming a Rerun or GitHub host off loopback are counted too, but only reported: on a shared
    machine another process (another user's viewer) may make them."""
    from rsrl_bringup.viewer import rerun_binary

    port = _free_port()
    display = f":{random.randint(300, 900)}"
    traced = tmp_path / "viewer.strace"
    wrapper = tmp_path / "traced-rerun"
    wrapper.write_text(f'#!/bin/sh\nexec strace -f -qq -o "{traced}" -e trace=connect,sendto,sendmsg,sendmmsg '
                       f'"{rerun_binary()}" "$@"\n')
    wrapper.chmod(0o755)
    xvfb = subprocess.Popen(["Xvfb", display, "-screen", "0", "1280x800x24", "-nolisten", "tcp"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    others = [name for name in up_interfaces() if name != "lo"]
    named = {name: FrameCapture(name, _names_a_viewer_host) for name in others}
    every_frame = {name: FrameCapture(name) for name in others}
    viewer_lo = FrameCapture("lo", lambda frame: _tcp_port(frame, port))
    env_proc = start_node("rsrl_env_node", "env_node", tmp_path, ros_args=["-p", "resend_period:=0.1"])
    watch = None
    try:
        time.sleep(1.0)   # Xvfb up
        watch = start_python_module(["rsrl_bringup.cli", "watch", "--port", str(port)], tmp_path, env={
            "DISPLAY": display, "WGPU_BACKEND": "vulkan", "RERUN_CLI_PATH": str(wrapper)})
        wait_for(lambda: "watching" in watch.output, 60, "rsrl watch with its viewer", process=watch)
        time.sleep(8.0)   # the viewer's start-up is when it would look anything up
    finally:
        if watch is not None:
            watch.interrupt()
        env_proc.interrupt()
        off_loopback = {name: c.close() for name, c in named.items()}
        total = {name: c.close() for name, c in every_frame.items()}
        on_loopback = viewer_lo.close()
        # the native viewer stays open after watch (as rr.spawn's does): the viewer, then strace
        started = [p for p in psutil.process_iter(["cmdline"]) if str(port) in (p.info["cmdline"] or [])]
        for proc in sorted(started, key=lambda p: os.path.basename((p.info["cmdline"] or [""])[0]) == "strace"):
            proc.kill()
        psutil.wait_procs(started, timeout=5)
        xvfb.kill()
        xvfb.wait()
    calls = _off_loopback_calls(traced.read_text())
    print(f"\nviewer test: {on_loopback} frames of the viewer's gRPC on lo; the viewer's connect/send calls "
          f"off loopback: {len(calls)}; frames naming a Rerun/GitHub host off loopback: {off_loopback}; "
          f"all frames off loopback meanwhile (any process): {total}")
    assert on_loopback > 0, "the capture saw no viewer traffic on loopback: it proves nothing"
    assert "connect(" in traced.read_text(), "strace recorded no connect at all: it proves nothing"
    assert calls == [], calls


def test_the_strace_reader_finds_a_dns_query():
    log = ('21730 connect(18, {sa_family=AF_INET, sin_port=htons(53), sin_addr=inet_addr("10.255.255.53")}, 16) = 0\n'
           '21731 connect(9, {sa_family=AF_INET, sin_port=htons(9876), sin_addr=inet_addr("127.0.0.1")}, 16) = 0\n'
           '21732 connect(7, {sa_family=AF_INET6, sin6_port=htons(443), sin6_flowinfo=htonl(0), '
           'inet_pton(AF_INET6, "2606:50c0::1", &sin6_addr), sin6_scope_id=0}, 28) = -1\n')
    assert [c.split()[0] for c in _off_loopback_calls(log)] == ["21730", "21732"]
