"""Random and malformed input: nodes stay up, refuse what is invalid with a reason, keep their state."""
from __future__ import annotations

import random

import numpy as np
import pytest
from fuzz_support import finite_in, fuzz_parameters, is_number, list_parameters
from ros_support import spinning_node, start_node, wait_for

pytestmark = pytest.mark.ros

READ_ONLY_ENV = ["env", "length_convention", "seed", "max_episode_steps", "num_envs", "mode",
                 "publish_joint_states", "executor"]
RCLPY_PARAMETERS = {"use_sim_time", "start_type_description_service"}   # rclpy's own
# CartPole/Acrobot: pole length [m] (docs/nodes.md); every other physical parameter of the kind
# is a double within its valid range (env_spec, the tables of docs/environments.md)
POLE_LENGTHS = {"CartPole": (0.05, 5.0), "Acrobot": (0.2, 3.0)}


def env_rules(kind="CartPole"):
    """The env node's rules; stateful: pole_length is refused while pole_length_range is active."""
    from rsrl_common.env_spec import ALL_ENV_SPECS

    length_range = [0.0, 0.0]
    lengths = POLE_LENGTHS[kind]
    physical = {p.name: p.valid_range for p in ALL_ENV_SPECS[kind].parameters if p.name != "pole_length"}

    def rules(name, value, current):
        nonlocal length_range
        if name in READ_ONLY_ENV:
            return None
        if name in physical:   # an integer is taken as that number (`ros2 param set` sends one)
            return finite_in(value, *physical[name])
        if name == "pole_length":
            length = finite_in(value, *lengths)
            if length is not None and length == current:
                return length          # the value it has: a no-op, accepted
            return length if length_range == [0.0, 0.0] else None
        if name == "rate_hz":
            return finite_in(value, 0.1, 10_000.0)
        if name == "resend_period":
            return finite_in(value, 0.05, 60.0)
        if name == "pole_length_range":
            if not isinstance(value, list) or len(value) != 2 or not all(is_number(v) for v in value):
                return None
            # an integer array is taken as the same numbers (`ros2 param set ... "[0, 0]"`)
            value = [float(v) for v in value]
            low, high = value
            ok = value == [0.0, 0.0] or (
                all(finite_in(v, *lengths) is not None for v in value) and low <= high)
            if ok:
                length_range = value
            return value if ok else None
        raise AssertionError(name)

    return rules


@pytest.mark.parametrize("kind, count", [("CartPole", 300), ("Acrobot", 100)])
def test_env_node_parameter_fuzz(tmp_path, kind, count):
    """Every parameter the node declares, listed from the node itself: a new one is fuzzed too
    (and fails the test until the rules here say what it accepts)."""
    env_proc = start_node("rsrl_env_node", "env_node", tmp_path, ros_args=["-p", "mode:=realtime",
                                                                           "-p", f"env:={kind}"])
    try:
        with spinning_node("fuzzer") as node:
            names = sorted(list_parameters(node, "/rsrl_env") - RCLPY_PARAMETERS)
            assert {"pole_length", "pole_length_range", "rate_hz", "resend_period", *READ_ONLY_ENV} < set(names)
            accepted, refused = fuzz_parameters(node, "/rsrl_env", names, env_rules(kind), count=count, seed=1)
            assert env_proc.alive(), env_proc.output[-2000:]
    finally:
        env_proc.interrupt()
    # (few are accepted: random values rarely fit, and pole_length is refused while a random
    # pole_length_range is active)
    assert accepted > count // 30 and refused > count // 2, (accepted, refused)
    assert "Traceback" not in env_proc.output


def test_env_node_survives_an_action_flood_and_applies_only_valid_actions(tmp_path):
    from rclpy.serialization import serialize_message

    from rsrl_common.topics import STREAM_QOS
    from rsrl_env_node.vector_env import make_vector_env
    from rsrl_msgs.msg import Action, EnvStep

    env_proc = start_node("rsrl_env_node", "env_node", tmp_path, ros_args=["-p", "seed:=11"])
    steps = {}
    rng = random.Random(3)
    try:
        with spinning_node("flooder") as node:
            publisher = node.create_publisher(Action, "agent/action", STREAM_QOS)
            node.create_subscription(EnvStep, "env/step",
                                     lambda m: steps.setdefault((m.episode[0], m.step[0]), m), STREAM_QOS)
            wait_for(lambda: (0, 0) in steps, 30, "first step", process=env_proc)
            # bytes that are no Action (the env reads actions as CDR bytes, rsrl_common.cdr)
            cut = serialize_message(Action(env_id=[0], episode=[0], step=[0], action=[1]))[:-10]
            for junk in (cut, b"\x01\x00\x00\x00" + bytes(40), b"\x00\x01\x00\x00\x05"):
                publisher.publish(junk)
            wait_for(lambda: "dropped action (malformed: Action: " in env_proc.output, 20,
                     "the log of an Action that does not decode", process=env_proc)
            for _ in range(3000):
                n = rng.choice([0, 1, 1, 2, 5])
                msg = Action()
                msg.env_id = [rng.choice([0, 0, 1, 7, 2**32 - 1]) for _ in range(n)]
                msg.episode = [rng.choice([1, 2, 2**32 - 1]) for _ in range(n)]   # never the current one
                msg.step = [rng.choice([0, 1, 2**32 - 1]) for _ in range(n + rng.choice([0, 0, 1]))]
                msg.action = [rng.choice([0, 1, -1, 2, 2**31 - 1, -2**31]) for _ in range(n)]
                publisher.publish(msg)
            # Out-of-range actions for the right (episode, step): dropped too.
            for bad in (-1, 2, 2**31 - 1):
                publisher.publish(Action(env_id=[0], episode=[0], step=[0], action=[bad]))
            wait_for(lambda: "dropped action" in env_proc.output, 20, "the drop log", process=env_proc)
            assert (0, 1) not in steps, "an invalid action advanced the env"
            publisher.publish(Action(env_id=[0], episode=[0], step=[0], action=[1]))
            wait_for(lambda: (0, 1) in steps, 20, "the valid step", process=env_proc)
            assert env_proc.alive()
    finally:
        env_proc.interrupt()
    core = make_vector_env("CartPole", seed=11, seed_every_episode=True)   # as the env node
    core.reset()
    obs, *_ = core.step(np.array([1]))
    np.testing.assert_array_equal(np.asarray(steps[(0, 1)].observation), obs[0].astype(np.float64))
    assert "Traceback" not in env_proc.output
