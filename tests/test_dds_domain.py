"""The test session's domain is one nobody else on the machine uses (rsrl_common.dds_domain)."""
from __future__ import annotations

import os
import socket

import pytest

from rsrl_common.dds_domain import (
    MARKER_OFFSET,
    bound_udp_ports,
    claim_free_domain,
    domain_in_use,
    domain_ports,
)


def _free_candidates(n: int) -> list[int]:
    bound = bound_udp_ports()
    return [d for d in range(1, 102) if not domain_in_use(d, bound)][:n]


def test_ports_follow_the_rtps_default_mapping():
    assert domain_ports(0)[0] == 7400
    assert domain_ports(57)[10] == 21660  # participant 0's metatraffic unicast, as Fast DDS binds it
    assert len(domain_ports(3)) == 250


def test_a_domain_with_any_socket_in_its_range_is_skipped():
    first, second = _free_candidates(2)
    squatter = socket.socket(socket.AF_INET6, socket.SOCK_DGRAM)  # udp6 is read as well as udp
    squatter.bind(("::1", domain_ports(first)[11]))
    try:
        assert domain_in_use(first)
        claim = claim_free_domain(candidates=[first, second])
        assert claim.domain == second
        claim.release()
    finally:
        squatter.close()


def test_a_claim_is_exclusive_until_released():
    [domain] = _free_candidates(1)
    claim = claim_free_domain(candidates=[domain])
    assert domain_ports(domain)[MARKER_OFFSET] in bound_udp_ports()
    with pytest.raises(RuntimeError, match="no free ROS domain"):
        claim_free_domain(candidates=[domain])
    claim.release()
    again = claim_free_domain(candidates=[domain])
    assert again.domain == domain
    again.release()


def test_reserved_ids_are_never_claimed():
    with pytest.raises(RuntimeError):
        claim_free_domain(candidates=[0, 42], reserved={0, 42})


def test_this_session_holds_its_own_domain():
    """conftest claimed ROS_DOMAIN_ID (unless RSRL_TEST_DOMAIN_ID forced one): nobody can claim it."""
    import conftest

    if conftest.DOMAIN_CLAIM is None:
        pytest.skip("RSRL_TEST_DOMAIN_ID forced the domain")
    domain = int(os.environ["ROS_DOMAIN_ID"])
    assert conftest.DOMAIN_CLAIM.domain == domain
    with pytest.raises(RuntimeError):
        claim_free_domain(candidates=[domain])
