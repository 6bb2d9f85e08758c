"""A message's serialized bytes (CDR, what DDS sends) read into numpy arrays and written from them.

Why: rclpy turns every message it takes into a Python object, field by field through the generated
setters, and every message it publishes back into C. For the lockstep loop's small EnvStep and
Action messages that conversion is most of a round trip: a one-process ping-pong of the two made
~14,000 round trips/s with messages and ~58,000 with raw bytes (`raw=True` subscriptions, bytes
published; bench_ros_loop.py measures the loop). So the env and agent nodes read and write those
two topics as bytes with this module; every other subscriber (the evaluator, `ros2 topic echo`, a
bag) sees the same messages, because the bytes are what rclpy would have published
(tests/test_cdr.py checks both directions against rclpy.serialization).

The layout is plain little-endian CDR (XCDR1, encapsulation 0x0001), as rmw_fastrtps and
rmw_cyclonedds write ROS 2 messages: the 4-byte encapsulation header, then the fields in their
.msg order, nested messages inline; a primitive aligned to its size (from the end of the header);
a string as a uint32 length counting its NUL, the bytes, the NUL; a sequence as a uint32 count
and, if it has elements, the elements aligned to their size. The codec is made from the message
class's own field list (get_fields_and_field_types), so a field added to a .msg is picked up.
It supports the field types our messages use: integers, floats, bools, strings, sequences of
numbers, bools or strings, and nested messages of those.

Checks: encode() refuses a value that does not fit its field (an integer out of the field's
range, a float given for an integer field) with a CdrError naming the field, where numpy's cast
would silently wrap it. decode() refuses bytes left over after the last field, beyond the slack
that Fast DDS's serializer leaves: it sizes a message before writing it with a pessimistic
alignment of every empty sequence, so a message with empty sequences can carry a few
uninitialised bytes at its end (8 for an EnvStep with an empty float64 sequence, measured in
tests/test_cdr.py against rclpy.serialization); the payload is also padded to 4 bytes.
"""
from __future__ import annotations

import importlib
import struct
from typing import Dict, List, Tuple

import numpy as np

ENCAPSULATION_LE = b"\x00\x01\x00\x00"   # CDR, little endian, no options
_HEADER = len(ENCAPSULATION_LE)
_PRIMITIVES = {   # rosidl type -> numpy dtype (little endian)
    "boolean": "?", "octet": "u1", "uint8": "u1", "int8": "i1", "char": "u1",
    "int16": "<i2", "uint16": "<u2", "int32": "<i4", "uint32": "<u4", "int64": "<i8", "uint64": "<u8",
    "float": "<f4", "double": "<f8",
}
_STRUCT = {"?": "<?", "u1": "<B", "i1": "<b", "<i2": "<h", "<u2": "<H", "<i4": "<i", "<u4": "<I",
           "<i8": "<q", "<u8": "<Q", "<f4": "<f", "<f8": "<d"}
_COUNT = struct.Struct("<I")
_PAYLOAD_ALIGN = 4              # the payload is padded to a multiple of 4 bytes
_SLACK_PER_EMPTY_SEQUENCE = 8   # Fast DDS may size an empty sequence as if aligned for 8-byte elements
_PAD = [b"\x00" * k for k in range(8)]
SCALAR, STRING, SEQUENCE, STRINGS = 0, 1, 2, 3
Plan = List[Tuple[str, int, np.dtype, struct.Struct]]


def time_fields(clock) -> Tuple[int, int]:
    """(sec, nanosec) of an rclpy clock's current time: a builtin_interfaces/Time's fields for
    encode(), as Time.to_msg() would give them."""
    return divmod(clock.now().nanoseconds, 1_000_000_000)


class CdrError(ValueError):
    """The bytes are not a message of this type in little-endian CDR, or a value does not fit its field."""


_INT_RANGE = {np.dtype(d): (int(np.iinfo(d).min), int(np.iinfo(d).max))
              for d in ("u1", "i1", "<i2", "<u2", "<i4", "<u4", "<i8", "<u8")}


def _checked_array(name: str, value, dtype: np.dtype) -> np.ndarray:
    """value as a contiguous array of dtype, refusing values the cast would change (wrap, truncate).

    Cheap on the nodes' hot path: no check when the given dtype casts safely, and the range of a
    short array is taken on Python ints (numpy's min/max cost microseconds each on tiny arrays)."""
    given = value if isinstance(value, np.ndarray) else np.asarray(value)
    if given.dtype == dtype or not given.size or np.can_cast(given.dtype, dtype, "safe"):
        return np.ascontiguousarray(given, dtype=dtype)
    if dtype.kind in "iu" and given.dtype.kind in "fO" and not isinstance(value, np.ndarray) \
            and all(isinstance(v, int | np.integer) for v in value):
        # Python ints beyond int64 (a uint64 seed) make numpy pick float64 or object: check them as ints
        items = [int(v) for v in value]
        lowest, highest = _INT_RANGE[dtype]
        for v in items:
            if not lowest <= v <= highest:
                raise CdrError(f"{name}: {v} is outside the field's range [{lowest}, {highest}]")
        return np.array(items, dtype=dtype)
    if dtype.kind in "iu":
        if given.dtype.kind not in "iub":
            raise CdrError(f"{name}: {given.dtype} values given for an integer field ({dtype})")
        if given.size <= 16:
            items = given.ravel().tolist()
            low, high = min(items), max(items)
        else:
            low, high = int(given.min()), int(given.max())
        lowest, highest = _INT_RANGE[dtype]
        if low < lowest or high > highest:
            bad = low if low < lowest else high
            raise CdrError(f"{name}: {bad} is outside the field's range [{lowest}, {highest}]")
    elif dtype.kind == "b" and (given.dtype.kind not in "iu" or not np.isin(given, (0, 1)).all()):
        raise CdrError(f"{name}: {given.dtype} values given for a bool field")
    return np.ascontiguousarray(given, dtype=dtype)


def _plan(msg_class, prefix: str = "") -> Plan:
    """The flattened fields of msg_class: (dotted name, kind, element dtype, struct of one scalar)."""
    plan: Plan = []
    for name, kind in msg_class.get_fields_and_field_types().items():
        dotted = prefix + name
        if kind in _PRIMITIVES:
            dtype = np.dtype(_PRIMITIVES[kind])
            plan.append((dotted, SCALAR, dtype, struct.Struct(_STRUCT[_PRIMITIVES[kind]])))
        elif kind == "string":
            plan.append((dotted, STRING, np.dtype("u1"), _COUNT))
        elif kind == "sequence<string>":
            plan.append((dotted, STRINGS, np.dtype("u1"), _COUNT))
        elif kind.startswith("sequence<") and kind[9:-1] in _PRIMITIVES:
            dtype = np.dtype(_PRIMITIVES[kind[9:-1]])
            plan.append((dotted, SEQUENCE, dtype, _COUNT))
        elif "/" in kind and "<" not in kind and "[" not in kind:
            package, type_name = kind.split("/")
            nested = getattr(importlib.import_module(f"{package}.msg"), type_name)
            plan.extend(_plan(nested, dotted + "."))
        else:
            raise TypeError(f"{msg_class.__name__}.{name}: field type {kind} is not supported by rsrl_common.cdr")
    return plan


def _read_string(data: bytes, pos: int, count: int, name: str) -> Tuple[str, int]:
    """The string of `count` bytes (its NUL included) at pos, and the position after it."""
    raw = data[_HEADER + pos:_HEADER + pos + count]
    if len(raw) != count or (count and raw[-1:] != b"\x00"):
        raise CdrError(f"{name}: a string of {count} bytes does not fit or has no NUL")
    return (raw[:-1].decode("utf-8") if count else ""), pos + count


class MessageCodec:
    """decode(bytes) -> {dotted field name: value}; encode({dotted field name: value}) -> bytes.

    Values: a Python int/float/bool for a primitive, str for a string, a list of str for a
    sequence of strings, a numpy array (read-only, on the bytes) for any other sequence.
    encode() takes any array-like for a sequence and checks
    ranges: a value that does not fit its field's type raises CdrError naming the field.
    """

    def __init__(self, msg_class):
        self.msg_class = msg_class
        self.plan = _plan(msg_class)
        self.fields = [name for name, *_ in self.plan]

    def decode(self, data: bytes) -> Dict[str, object]:
        if data[:2] != ENCAPSULATION_LE[:2]:
            raise CdrError(f"encapsulation {data[:4].hex()} is not little-endian CDR ({ENCAPSULATION_LE.hex()})")
        out: Dict[str, object] = {}
        pos = 0                       # from the end of the encapsulation header
        empty_sequences = 0
        try:
            for name, kind, dtype, scalar in self.plan:
                if kind == SCALAR:
                    pos += -pos % dtype.itemsize
                    out[name] = scalar.unpack_from(data, _HEADER + pos)[0]
                    pos += dtype.itemsize
                    continue
                pos += -pos % 4
                (count,) = _COUNT.unpack_from(data, _HEADER + pos)
                pos += 4
                if kind == STRING:
                    out[name], pos = _read_string(data, pos, count, name)
                    continue
                if kind == STRINGS:
                    texts = []
                    for _ in range(count):
                        pos += -pos % 4
                        (length,) = _COUNT.unpack_from(data, _HEADER + pos)
                        text, pos = _read_string(data, pos + 4, length, name)
                        texts.append(text)
                    out[name] = texts
                    continue
                if count:
                    pos += -pos % dtype.itemsize
                else:
                    empty_sequences += 1
                out[name] = np.frombuffer(data, dtype, count, _HEADER + pos)
                pos += count * dtype.itemsize
        except (struct.error, ValueError) as e:
            if isinstance(e, CdrError):
                raise
            raise CdrError(f"{self.msg_class.__name__}: {len(data)} bytes end inside field {name} ({e})") from None
        trailing = len(data) - _HEADER - pos
        if trailing > _SLACK_PER_EMPTY_SEQUENCE * empty_sequences + _PAYLOAD_ALIGN - 1:
            raise CdrError(f"{self.msg_class.__name__}: {trailing} bytes left after the last field "
                           f"({len(data)} bytes, the fields end at {_HEADER + pos})")
        return out

    def encode(self, values: Dict[str, object]) -> bytes:
        parts = [ENCAPSULATION_LE]
        pos = 0
        for name, kind, dtype, scalar in self.plan:
            value = values[name]
            if kind == SCALAR:
                pad = -pos % dtype.itemsize
                if dtype.kind in "iu" and not isinstance(value, int | np.integer):
                    raise CdrError(f"{name}: {value!r} given for an integer field ({dtype})")
                try:
                    packed = scalar.pack(value)
                except (struct.error, OverflowError) as e:
                    raise CdrError(f"{name}: {value!r} does not fit the field ({dtype}: {e})") from None
                parts.append(_PAD[pad] + packed)
                pos += pad + dtype.itemsize
                continue
            pad = -pos % 4
            pos += pad + 4
            if kind == STRING:
                text = value.encode("utf-8") + b"\x00"   # type: ignore[attr-defined]
                parts.append(_PAD[pad] + _COUNT.pack(len(text)) + text)
                pos += len(text)
                continue
            if kind == STRINGS:
                parts.append(_PAD[pad] + _COUNT.pack(len(value)))   # type: ignore[arg-type]
                for item in value:   # type: ignore[attr-defined]
                    text = item.encode("utf-8") + b"\x00"
                    pad = -pos % 4
                    parts.append(_PAD[pad] + _COUNT.pack(len(text)) + text)
                    pos += pad + 4 + len(text)
                continue
            array = _checked_array(name, value, dtype)
            count = array.size
            align = -pos % dtype.itemsize if count else 0
            parts.append(_PAD[pad] + _COUNT.pack(count) + _PAD[align] + array.tobytes())
            pos += align + count * dtype.itemsize
        return b"".join(parts)
