"""Every rsrl_msgs type goes through real DDS between two processes and arrives intact."""
from pathlib import Path

import pytest
from ros_support import spinning_node, start_python, wait_for

pytestmark = pytest.mark.ros
HERE = Path(__file__).resolve().parent


def _as_plain(msg):
    """Message -> nested plain Python (lists for arrays) so equality is value equality."""
    if hasattr(msg, "get_fields_and_field_types"):
        return {name: _as_plain(getattr(msg, name)) for name in msg.get_fields_and_field_types()}
    if isinstance(msg, list | tuple) or type(msg).__name__ in ("array", "ndarray"):
        return [_as_plain(x) for x in msg]
    return msg


def test_every_message_type_crosses_dds_intact(tmp_path):
    import interface_samples

    publisher = start_python(HERE / "interface_publisher.py", tmp_path)
    received = {}
    try:
        with spinning_node("interface_listener") as node:
            for topic, (cls, _) in interface_samples.SAMPLES.items():
                node.create_subscription(cls, topic, lambda m, t=topic: received.setdefault(t, m), 10)
            wait_for(lambda: len(received) == len(interface_samples.SAMPLES), 30,
                     "one message of every type", process=publisher)
    finally:
        publisher.interrupt()

    for topic, (_, make) in interface_samples.SAMPLES.items():
        expected = make()
        assert _as_plain(received[topic]) == _as_plain(expected), topic
    # Spot checks that do not rely on the converter: stamps and arrays of extreme values.
    step = received["env_step"]
    assert (step.header.stamp.sec, step.header.stamp.nanosec) == (1765500000, 123456789)
    assert list(step.observation)[7:9] == [1e-300, -1e300]
    assert list(step.episode)[2] == 2**32 - 1
    assert list(received["action"].action)[2] == -2**31
    assert [list(r.cvar) for r in received["risk_report"].rows][1] == [80.25, 187.5]


def test_reset_service_round_trip(tmp_path):
    import interface_samples

    from rsrl_msgs.srv import Reset

    publisher = start_python(HERE / "interface_publisher.py", tmp_path)
    try:
        with spinning_node("reset_client") as node:
            client = node.create_client(Reset, "reset")
            assert client.wait_for_service(timeout_sec=30), publisher.output
            future = client.call_async(interface_samples.reset_request())
            wait_for(future.done, 10, "the reset response", process=publisher)
            response = future.result()
    finally:
        publisher.interrupt()
    assert response.success is True
    assert response.message == "seed -123456789012"
    assert response.episode == 12


def test_node_executables_are_where_ros2_run_looks():
    """`ros2 run PKG EXE` resolves AMENT_PREFIX_PATH -> <prefix>/lib/PKG/EXE; all four are there."""
    from ros_support import node_executable

    for package, executable in [("rsrl_env_node", "env_node"), ("rsrl_agent_node", "agent_node"),
                                ("rsrl_eval_node", "eval_node"), ("rsrl_bringup", "rsrl")]:
        path = Path(node_executable(package, executable))
        first_line = path.read_text().splitlines()[0]
        assert first_line.startswith("#!") and ".venv/bin/python" in first_line, first_line
