"""Declaring parameters the way ROS users expect, with one validation path.

Every parameter gets a ParameterDescriptor (description, range, read_only). Runtime changes go
through one on-set callback per node that returns SetParametersResult(successful=False,
reason=...) for a bad value, so the old value stays. Two conveniences for the command line:
- `ros2 param set /node x 1` sends an INTEGER; for a double parameter that integer is taken as
  the same number (a pre-set callback turns it into a DOUBLE before validation);
- `--ros-args -p x:=1` at start-up likewise.
"""
from __future__ import annotations

import math
from typing import Callable, Iterable

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.node import Node
from rclpy.parameter import Parameter


def describe(description: str, *, read_only: bool = False, float_range: tuple | None = None,
             int_range: tuple | None = None, choices: Iterable[str] | None = None,
             constraints: str = "") -> ParameterDescriptor:
    """A ParameterDescriptor; choices/constraints go into additional_constraints for `describe`."""
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    if float_range is not None:
        descriptor.floating_point_range = [
            FloatingPointRange(from_value=float(float_range[0]), to_value=float(float_range[1]), step=0.0)]
    if int_range is not None:
        descriptor.integer_range = [
            IntegerRange(from_value=int(int_range[0]), to_value=int(int_range[1]), step=1)]
    notes = []
    if choices is not None:
        notes.append("one of: " + ", ".join(choices))
    if constraints:
        notes.append(constraints)
    descriptor.additional_constraints = "; ".join(notes)
    return descriptor


def declare(node: Node, name: str, default, descriptor: ParameterDescriptor):
    """Declare a parameter and return its value; an integer override of a double is converted."""
    try:
        return node.declare_parameter(name, default, descriptor).value
    except InvalidParameterTypeException:
        # rclpy has no public accessor for the command-line overrides of a node.
        override = getattr(node, "_parameter_overrides", {}).get(name)
        value = override.value if override is not None else None
        if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
            return node.declare_parameter(name, float(value), descriptor, ignore_override=True).value
        raise


def accept_integers_for_doubles(node: Node, double_names: Iterable[str]) -> None:
    """Register a pre-set callback: INTEGER values for the given double parameters become DOUBLE.

    rclpy concatenates the lists returned by several pre-set callbacks, so a node must not
    register another one beside this.
    """
    names = set(double_names)

    def convert(parameters: list[Parameter]) -> list[Parameter]:
        return [Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
                if p.name in names and p.type_ == Parameter.Type.INTEGER else p
                for p in parameters]

    node.add_pre_set_parameters_callback(convert)


def check_finite_in_range(value, low: float, high: float, unit: str = "") -> str | None:
    """None if value is a finite number inside [low, high]; otherwise the reason it is not."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return f"must be a number, got {type(value).__name__} {value!r}"
    if not math.isfinite(value):
        return f"must be finite, got {value}"
    if not low <= value <= high:
        return f"must be within [{low}, {high}]{(' ' + unit) if unit else ''}, got {value}"
    return None


Validator = Callable[[object], "str | None"]


def validate_changes(node: Node, validators: dict[str, Validator], frozen: dict[str, str]):
    """Register the node's on-set callback.

    validators: name -> function returning None (accept) or a reason (refuse).
    frozen: name -> reason why it cannot change while the node runs (refused with that reason).
    Parameters not named in either are accepted as rclpy's descriptors allow.
    """
    def on_set(parameters: list[Parameter]) -> SetParametersResult:
        for p in parameters:
            if p.name in frozen:
                return SetParametersResult(successful=False, reason=f"{p.name}: {frozen[p.name]}")
            check = validators.get(p.name)
            if check is not None:
                reason = check(p.value)
                if reason is not None:
                    return SetParametersResult(successful=False, reason=f"{p.name} {reason}")
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)

