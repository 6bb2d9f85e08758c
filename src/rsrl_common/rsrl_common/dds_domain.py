"""A ROS domain of our own on this machine: a ROS_DOMAIN_ID that no other DDS participant uses.

Why: two test sessions (or a test session and a benchmark, or two CI jobs on one host) that share
a domain see each other's nodes. A fixed id such as 44 is not private; CI once failed 11 tests
because another graph in domain 44 answered our topics and parameter calls.

How: DDS maps domain d to the UDP ports 7400 + 250 d ... 7400 + 250 d + 249 (the RTPS default
port mapping, used by Fast DDS and Cyclone DDS). A domain is in use when any socket of this network
namespace is bound in its range; /proc/net/udp lists every process's sockets, whoever owns them.
We claim a free domain by binding one port of its range ourselves and holding that socket for as
long as we use the domain: a later claimer sees the port bound, and two claimers racing for the
same port cannot both bind it. The port is the one participant index 119 would use, which no
graph of ours reaches (Fast DDS would simply skip it).
"""
from __future__ import annotations

import os
import random
import socket
from collections.abc import Iterable
from pathlib import Path

PORT_BASE = 7400        # RTPS PB
DOMAIN_GAIN = 250       # RTPS DG: ports per domain
MARKER_OFFSET = 248     # metatraffic unicast port of participant index 119: 10 + 2 * 119
# 0 is every ROS user's default; 42 and 43 are env.sh's and `make demo`'s. Above 101 the ports
# reach Linux's ephemeral range (32768+), so DDS itself advises against those ids.
RESERVED = frozenset({0, 42, 43})
CANDIDATES = range(1, 102)


def domain_ports(domain: int) -> range:
    start = PORT_BASE + DOMAIN_GAIN * domain
    return range(start, start + DOMAIN_GAIN)


def bound_udp_ports(proc_net: Path = Path("/proc/net")) -> set[int]:
    """Local ports of every UDP socket (IPv4 and IPv6) in this network namespace."""
    ports: set[int] = set()
    for name in ("udp", "udp6"):
        try:
            lines = (proc_net / name).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            local_address = line.split()[1]          # "0100007F:5494" (hex ip:port)
            ports.add(int(local_address.rsplit(":", 1)[1], 16))
    return ports


def domain_in_use(domain: int, bound: set[int] | None = None) -> bool:
    bound = bound_udp_ports() if bound is None else bound
    return any(port in bound for port in domain_ports(domain))


class DomainClaim:
    """A domain id held by an open socket on its marker port; release() (or exit) frees it."""

    def __init__(self, domain: int, marker: socket.socket):
        self.domain = domain
        self._marker: socket.socket | None = marker

    def release(self) -> None:
        if self._marker is not None:
            self._marker.close()
            self._marker = None

    def __repr__(self) -> str:
        return f"DomainClaim(domain={self.domain})"


def claim_free_domain(candidates: Iterable[int] = CANDIDATES, reserved: Iterable[int] = RESERVED,
                      rng: random.Random | None = None) -> DomainClaim:
    """The first free domain among candidates (in random order, so that concurrent claimers spread
    out), held until release(). Raises RuntimeError if every candidate is in use."""
    rng = rng or random.Random(os.getpid() ^ int.from_bytes(os.urandom(4), "little"))
    order = [d for d in candidates if d not in set(reserved)]
    rng.shuffle(order)
    bound = bound_udp_ports()
    for domain in order:
        if domain_in_use(domain, bound):
            continue
        marker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            marker.bind(("127.0.0.1", domain_ports(domain)[MARKER_OFFSET]))
        except OSError:          # a concurrent claimer was faster
            marker.close()
            continue
        # Re-check: a graph may have started in this domain between the scan and the bind.
        if any(p in bound_udp_ports() for p in domain_ports(domain) if p != marker.getsockname()[1]):
            marker.close()
            continue
        return DomainClaim(domain, marker)
    raise RuntimeError(f"no free ROS domain among {len(order)} candidates: every one has DDS sockets bound")


def claim_for_session(override_variable: str) -> DomainClaim | None:
    """Set ROS_DOMAIN_ID for this process and its children: the value of override_variable if the
    user set one (their choice, not checked), else a freshly claimed free domain. The claim is
    returned so the caller keeps its socket open; None when the override was used."""
    explicit = os.environ.get(override_variable)
    if explicit:
        os.environ["ROS_DOMAIN_ID"] = explicit
        return None
    claim = claim_free_domain()
    os.environ["ROS_DOMAIN_ID"] = str(claim.domain)
    return claim
