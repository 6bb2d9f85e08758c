"""Random bad input for nodes: parameter values of every type and shape, checked against rules
written here independently of the nodes' own validation."""
from __future__ import annotations

import math
import random

from ros_support import wait_for

SPECIAL_FLOATS = [float("nan"), float("inf"), float("-inf"), 0.0, -0.0, -1.0, 1e308, -1e308, 5e-324]


def random_value(rng: random.Random):
    kind = rng.choice(["int", "float", "special", "str", "bool", "floats", "ints", "strs", "bools",
                       "plausible", "plausible", "plausible_pair"])
    if kind == "plausible":  # often valid: keeps the accepted path exercised too
        return rng.choice([rng.uniform(0.0, 3.0), float(rng.randint(1, 3)), rng.randint(0, 3)])
    if kind == "plausible_pair":
        return sorted([rng.uniform(0.1, 2.0), rng.uniform(0.1, 2.0)])[:: rng.choice([1, 1, -1])]
    if kind == "int":
        return rng.choice([0, 1, -1, 2**31, -2**62, rng.randint(-1000, 1000)])
    if kind == "float":
        return rng.uniform(-10, 10) * 10 ** rng.randint(-3, 4)
    if kind == "special":
        return rng.choice(SPECIAL_FLOATS)
    if kind == "str":
        return rng.choice(["", "nan", "abc", "r_ac", "CartPole", "Acrobot", "train", "eval", "0.5",
                           "lockstep", "realtime", "\u00e9\u00e8", "x" * 300])
    if kind == "bool":
        return rng.choice([True, False])
    n = rng.choice([0, 1, 2, 2, 3, 7])
    if kind == "floats":
        return [rng.choice([rng.uniform(-2, 6), *SPECIAL_FLOATS]) for _ in range(n)]
    if kind == "ints":
        return [rng.randint(-5, 5) for _ in range(n)] or [0]
    if kind == "strs":
        return [rng.choice(["a", "", "0.3"]) for _ in range(n)] or ["a"]
    return [rng.choice([True, False]) for _ in range(n)] or [True]


def _plain(parameter_value):
    from rclpy.parameter import parameter_value_to_python

    value = parameter_value_to_python(parameter_value)
    return list(value) if isinstance(value, list | tuple) or type(value).__name__ == "array" else value


def same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    return a == b and type(a) is type(b) or (isinstance(a, float) and isinstance(b, float) and a == b)


def fuzz_parameters(node, target: str, names: list[str], accept, count: int, seed: int = 0):
    """Send `count` random set_parameters calls to `target` (fully qualified node name).

    accept(name, value, current) -> the value the parameter must hold afterwards if the node
    must accept it, or None if the node must refuse it. Returns (accepted, refused) counts.
    Every refusal must carry a reason and leave the value as it was.
    """
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    rng = random.Random(seed)
    client = AsyncParameterClient(node, target)
    assert client.wait_for_services(timeout_sec=20), f"no parameter services on {target}"

    def get(name):
        future = client.get_parameters([name])
        wait_for(future.done, 10, f"get {name}")
        return _plain(future.result().values[0])

    accepted = refused = 0
    for i in range(count):
        name = rng.choice(names)
        value = random_value(rng)
        before = get(name)
        try:
            parameter = Parameter(name, value=value)
        except Exception:  # a value rclpy itself cannot express (e.g. huge int): not sent
            continue
        future = client.set_parameters([parameter])
        wait_for(future.done, 10, f"set {name}={value!r}")
        result = future.result().results[0]
        after = get(name)
        expected = accept(name, value, before)
        if expected is None:
            assert not result.successful, f"call {i}: {name}={value!r} was accepted; now {after!r}"
            assert result.reason, f"call {i}: refusal of {name}={value!r} without a reason"
            assert same(after, before), f"call {i}: refused {name}={value!r} changed it {before!r} -> {after!r}"
            refused += 1
        else:
            assert result.successful, f"call {i}: {name}={value!r} refused: {result.reason}"
            assert same(after, expected), f"call {i}: {name}={value!r} gave {after!r}, want {expected!r}"
            accepted += 1
    return accepted, refused


def list_parameters(node, target: str) -> set[str]:
    """The names of every parameter `target` (fully qualified node name) has declared."""
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(node, target)
    assert client.wait_for_services(timeout_sec=30), f"no parameter services on {target}"
    future = client.list_parameters()
    wait_for(future.done, 10, f"list the parameters of {target}")
    return set(future.result().result.names)


def is_number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def finite_in(value, low, high):
    """The float a double parameter must hold for value, or None (refused)."""
    if not is_number(value) or not math.isfinite(value) or abs(value) > 1e300:
        return None
    return float(value) if low <= value <= high else None
