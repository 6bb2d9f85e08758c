"""numpy -> rosidl array fields of a message object without per-element Python work (the env
and agent nodes exchange bytes instead, rsrl_common.cdr; this is for tests and benchmarks that
publish message objects).

rosidl's generated setters accept array.array of the field's typecode as is; building one from
numpy bytes is a memcpy, where a list would be checked element by element.
"""
from array import array

import numpy as np


def float64s(values) -> array:
    return array("d", np.ascontiguousarray(values, dtype=np.float64).tobytes())


def uint32s(values) -> array:
    return array("I", np.ascontiguousarray(values, dtype=np.uint32).tobytes())


def int32s(values) -> array:
    return array("i", np.ascontiguousarray(values, dtype=np.int32).tobytes())

