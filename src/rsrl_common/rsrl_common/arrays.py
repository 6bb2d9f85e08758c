"""numpy <-> rosidl array fields without per-element Python work.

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


def bools(values) -> list:
    return np.asarray(values, dtype=bool).tolist()


def to_numpy(field, dtype) -> np.ndarray:
    """A received array field (array.array, list or numpy) as a numpy array of dtype."""
    if isinstance(field, array):
        return np.frombuffer(field, dtype=field.typecode).astype(dtype, copy=False)
    return np.asarray(field, dtype=dtype)
