"""rsrl_common.cdr against rclpy's own serializer: the bytes the env and agent nodes publish and read.

Both directions, on random messages of the two types the nodes exchange as bytes (EnvStep,
Action), and of EpisodeSummary and JointState, which the evaluator records with it (strings,
floats, bools, a sequence of strings): decode(rclpy's bytes) gives the message's fields, and rclpy
reads encode(fields) back as the same message. No ROS graph is needed.
"""
import math
import random

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from rsrl_common.cdr import CdrError, MessageCodec
from rsrl_msgs.msg import Action, EnvStep, EpisodeSummary, RiskReport

U32, I32 = 2**32 - 1, 2**31


def _get(msg, dotted):
    for part in dotted.split("."):
        msg = getattr(msg, part)
    return msg


def _set(msg, dotted, value):
    *path, last = dotted.split(".")
    for part in path:
        msg = getattr(msg, part)
    setattr(msg, last, value)


def _same(a, b) -> bool:
    """Field values equal, NaN equal to NaN (a sequence as a list of Python numbers)."""
    a, b = (v.tolist() if hasattr(v, "tolist") else v for v in (a, b))   # numpy, array.array
    if isinstance(a, float) or isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or a == b
    if isinstance(a, str | bool | int):
        return a == b
    a, b = list(a), list(b)
    return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))


def _random_value(rng: random.Random, kind: str, n: int):
    special = [0.0, -0.0, float("nan"), float("inf"), float("-inf"), 1e-300, -1e300, 5e-324]
    special32 = [0.0, -0.0, float("nan"), float("inf"), float("-inf"), 1e-38, -3e38, 1e-45]
    def real():
        return rng.choice(special) if rng.random() < 0.2 else rng.uniform(-1e3, 1e3)
    def real32():   # a float32 value (what survives the field exactly)
        value = rng.choice(special32) if rng.random() < 0.2 else rng.uniform(-1e3, 1e3)
        return float(np.float32(value))
    return {
        "uint32": lambda: rng.choice([0, U32, rng.randint(0, U32)]),
        "int32": lambda: rng.choice([-I32, I32 - 1, rng.randint(-I32, I32 - 1)]),
        "uint64": lambda: rng.choice([0, 2**64 - 1, rng.randint(0, 2**64 - 1)]),
        "double": real,
        "boolean": lambda: rng.random() < 0.5,
        "string": lambda: rng.choice(["", "CartPole", "Acrobot", "ü-β ✓", "x" * rng.randint(0, 13)]),
        "sequence<uint32>": lambda: [rng.randint(0, U32) for _ in range(n)],
        "sequence<int32>": lambda: [rng.randint(-I32, I32 - 1) for _ in range(n)],
        "sequence<uint64>": lambda: [rng.choice([0, 2**64 - 1, rng.randint(0, 2**64 - 1)]) for _ in range(n)],
        "sequence<double>": lambda: [real() for _ in range(n * rng.choice([1, 4, 6]))],
        "sequence<float>": lambda: [real32() for _ in range(n * rng.choice([0, 1, 3]))],
        "sequence<boolean>": lambda: [rng.random() < 0.5 for _ in range(n)],
        "sequence<string>": lambda: [rng.choice(["", "cart", "pole", "ü-β ✓", "x" * rng.randint(0, 9)])
                                     for _ in range(n)],
    }[kind]()


def random_message(msg_class, rng: random.Random):
    """A message of msg_class with every field random, sequences of 0-4 (x D) elements."""
    msg = msg_class()
    types = {"builtin_interfaces/Time": {"sec": "int32", "nanosec": "uint32"},
             "std_msgs/Header": {"stamp": "builtin_interfaces/Time", "frame_id": "string"}}

    def fill(target, fields):
        for name, kind in fields.items():
            if kind in types:
                fill(getattr(target, name), types[kind])
            else:
                # lengths differ between sequences on purpose: the codec must not assume one n
                setattr(target, name, _random_value(rng, kind, rng.randint(0, 4)))
    fill(msg, msg_class.get_fields_and_field_types())
    return msg


CLASSES = [EnvStep, Action, EpisodeSummary, JointState]   # JointState: the evaluator's bags


@pytest.mark.parametrize("msg_class", CLASSES, ids=lambda c: c.__name__)
def test_decode_reads_what_rclpy_serializes(msg_class):
    codec, rng = MessageCodec(msg_class), random.Random(1)
    for _ in range(400):
        msg = random_message(msg_class, rng)
        fields = codec.decode(serialize_message(msg))
        assert set(fields) == set(codec.fields)
        for name in codec.fields:
            assert _same(fields[name], _get(msg, name)), (name, fields[name], _get(msg, name))


@pytest.mark.parametrize("msg_class", CLASSES, ids=lambda c: c.__name__)
def test_rclpy_reads_what_encode_writes(msg_class):
    codec, rng = MessageCodec(msg_class), random.Random(2)
    for _ in range(400):
        msg = random_message(msg_class, rng)
        fields = {name: _get(msg, name) for name in codec.fields}
        back = deserialize_message(codec.encode(fields), msg_class)
        for name in codec.fields:
            assert _same(_get(back, name), _get(msg, name)), name
        # and the bytes are rclpy's, except for the padding, which Fast DDS leaves uninitialised
        ours, theirs = codec.encode(fields), serialize_message(msg)
        assert len(ours) <= len(theirs)
        mine, rclpys = codec.decode(ours), codec.decode(theirs)
        for name in codec.fields:
            assert _same(mine[name], rclpys[name]), name


def test_encode_takes_the_nodes_numpy_arrays():
    """The env node passes int64 counters, float32 observations and bool arrays as they are."""
    codec = MessageCodec(EnvStep)
    fields = {name: 0 for name in codec.fields}
    fields.update({"header.frame_id": "CartPole", "env_id": np.arange(2), "episode": np.array([3, 4]),
                   "step": np.array([0, 199]), "observation_size": 4,
                   "observation": np.arange(8, dtype=np.float32) / 3, "reward": np.ones(2),
                   "terminated": np.array([True, False]), "truncated": np.zeros(2, dtype=bool),
                   "pole_length": np.array([0.5, 0.8]), "run_id": np.uint64(2**63 + 5),
                   "parameter_names": ["pole_length"], "parameter_values": np.array([0.5, 0.8])})
    msg = deserialize_message(codec.encode(fields), EnvStep)
    assert list(msg.episode) == [3, 4] and list(msg.step) == [0, 199]
    assert list(msg.observation) == [float(v) for v in np.arange(8, dtype=np.float32) / 3]
    assert msg.terminated == [True, False] and msg.truncated == [False, False]
    assert msg.run_id == 2**63 + 5 and msg.header.frame_id == "CartPole"
    assert list(msg.parameter_names) == ["pole_length"] and list(msg.parameter_values) == [0.5, 0.8]


def test_bytes_that_are_not_the_message_are_refused_with_the_field():
    codec = MessageCodec(EnvStep)
    data = serialize_message(random_message(EnvStep, random.Random(3)))
    with pytest.raises(CdrError, match="not little-endian CDR"):
        codec.decode(b"\x00\x00" + data[2:])          # big-endian encapsulation
    with pytest.raises(CdrError, match="end inside field run_id"):
        codec.decode(data[:-12])                       # cut inside the run id
    with pytest.raises(CdrError, match="end inside field header.stamp.sec"):
        codec.decode(b"\x00\x01\x00\x00")
    msg = EnvStep()
    msg.header.frame_id = "CartPole"
    cut = serialize_message(msg)
    with pytest.raises(CdrError, match="header.frame_id"):
        codec.decode(cut[:4 + 8] + (100).to_bytes(4, "little") + cut[16:])   # a string longer than the bytes


def test_a_field_type_it_cannot_read_is_named():
    with pytest.raises(TypeError, match="RiskReport.rows: field type sequence<rsrl_msgs/RiskRow>"):
        MessageCodec(RiskReport)


def _fields_of(msg_class, **values):
    codec = MessageCodec(msg_class)
    fields = {name: _get(msg_class(), name) for name in codec.fields}
    fields.update(values)
    return codec, fields


@pytest.mark.parametrize("field, value, message", [
    ("episode", np.array([2**40], dtype=np.int64), r"episode: 1099511627776 is outside the field's range \[0, 4294967295\]"),
    ("env_id", [0, -1], r"env_id: -1 is outside the field's range"),
    ("step", np.array([1.5]), r"step: float64 values given for an integer field"),
    ("observation_size", 2**32, r"observation_size: 4294967296 does not fit the field"),
    ("observation_size", 4.0, r"observation_size: 4.0 given for an integer field"),
    ("run_id", -5, r"run_id: -5 does not fit the field"),
    ("terminated", [2], r"terminated: int64 values given for a bool field"),
])
def test_encode_refuses_a_value_that_does_not_fit_its_field(field, value, message):
    """numpy's cast would wrap 2**40 into a uint32 (to 0) and a list's -1 raises a bare OverflowError."""
    codec, fields = _fields_of(EnvStep, **{field: value})
    with pytest.raises(CdrError, match=message):
        codec.encode(fields)


def test_encode_accepts_the_edges_of_each_range():
    codec, fields = _fields_of(EnvStep, env_id=np.array([0, U32], dtype=np.int64), run_id=2**64 - 1,
                               terminated=np.array([1, 0]), observation_size=np.uint32(U32))
    msg = deserialize_message(codec.encode(fields), EnvStep)
    assert list(msg.env_id) == [0, U32] and msg.run_id == 2**64 - 1 and msg.terminated == [True, False]


def test_decode_refuses_bytes_left_after_the_last_field():
    codec = MessageCodec(Action)
    msg = random_message(Action, random.Random(4))
    msg.env_id, msg.episode, msg.step, msg.action = [1], [2], [3], [1]   # no empty sequence: no slack
    msg.action_values = [0.5]
    data = serialize_message(msg)
    assert codec.decode(data + b"\x00" * 3)["action"].tolist() == [1]      # payload padding to 4
    with pytest.raises(CdrError, match="4 bytes left after the last field"):
        codec.decode(data + b"\x00" * 4)
    with pytest.raises(CdrError, match="bytes left after the last field"):
        codec.decode(data + serialize_message(msg)[4:])                    # two messages in one


def test_decode_accepts_the_slack_fast_dds_leaves_after_empty_sequences():
    """rclpy's bytes of an EnvStep whose reward sequence is empty end in 8 uninitialised bytes."""
    msg = random_message(EnvStep, random.Random(5))
    msg.env_id, msg.episode, msg.step, msg.reward = [0], [1], [2], []
    msg.observation, msg.terminated, msg.truncated, msg.pole_length = [0.5] * 4, [False], [False], [0.5]
    codec = MessageCodec(EnvStep)
    theirs = serialize_message(msg)
    assert len(theirs) > len(codec.encode(codec.decode(theirs)))        # the slack is there
    assert codec.decode(theirs)["pole_length"].tolist() == [0.5]


def test_encode_takes_a_list_of_python_ints_beyond_int64():
    """numpy makes [2**64 - 1, 3] a float64 array; the codec checks such a list as ints."""
    codec, fields = _fields_of(EnvStep, episode_seed=[2**64 - 1, 3])
    assert list(deserialize_message(codec.encode(fields), EnvStep).episode_seed) == [2**64 - 1, 3]
    with pytest.raises(CdrError, match="episode_seed: 18446744073709551616 is outside"):
        codec.encode(_fields_of(EnvStep, episode_seed=[2**64, 3])[1])
