"""Declaring parameters the way ROS users expect, with one validation path.

Every parameter gets a ParameterDescriptor (description, range, read_only). Runtime changes go
through one on-set callback per node that returns SetParametersResult(successful=False,
reason=...) for a bad value, so the old value stays. Two conveniences for the command line:
- `ros2 param set /node x 1` sends an INTEGER; for a double parameter that integer is taken as
  the same number (a pre-set callback turns it into a DOUBLE before validation);
- `--ros-args -p x:=1` at start-up likewise; an integer array for a double array
  (`pole_length_range "[0, 0]"`) likewise.
Setting a parameter to the value it already has is a no-op: it is accepted without validation and
the node's "changed" callbacks do not see it (so `ros2 param load` of a `ros2 param dump` works).
Fixed parameters are `read_only` in their descriptors: rclpy refuses any set of them.
A bad start-up value (`-p num_envs:=0`, `-p pole_length:=abc`) stops the node with one line
`error: parameter ...` and exit code 2 (rsrl_common.spin.run prints it), never a traceback.
"""
from __future__ import annotations

import math
from typing import Callable, Iterable

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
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


def _type_text(default) -> str:
    if isinstance(default, list):
        return f"a list of {_type_text(default[0]).split(' ', 1)[1]}s" if default else "a list"
    return {bool: "a boolean", int: "an integer", float: "a number",
            str: "a string"}.get(type(default), type(default).__name__)


def _range_text(descriptor: ParameterDescriptor) -> str:
    for ranges in (descriptor.floating_point_range, descriptor.integer_range):
        if ranges:
            return f"within [{ranges[0].from_value:g}, {ranges[0].to_value:g}]"
    return "valid"


def declare(node: Node, name: str, default, descriptor: ParameterDescriptor,
            check: Validator | None = None):
    """Declare a parameter and return its value; an integer override of a double is converted.

    A start-up value of the wrong type, outside the descriptor's range, or refused by `check`
    raises SystemExit with a one-line reason (the node exits with code 2).
    """
    try:
        value = node.declare_parameter(name, default, descriptor).value
    except InvalidParameterTypeException:
        given = start_up_value(node, name)
        if isinstance(default, float) and isinstance(given, int) and not isinstance(given, bool):
            value = node.declare_parameter(name, float(given), descriptor, ignore_override=True).value
        elif isinstance(default, list) and isinstance(given, list) and all(
                isinstance(v, int) and not isinstance(v, bool) for v in given) and (
                not default or isinstance(default[0], float)):
            value = node.declare_parameter(name, [float(v) for v in given], descriptor,
                                           ignore_override=True).value
        else:
            raise SystemExit(f"parameter {name} must be {_type_text(default)}, got {given!r}") from None
    except InvalidParameterValueException:
        given = start_up_value(node, name)
        raise SystemExit(f"parameter {name} must be {_range_text(descriptor)}, got {given!r}") from None
    if check is not None:
        reason = check(value)
        if reason is not None:
            raise SystemExit(f"parameter {name} {reason}")
    return value


def start_up_value(node: Node, name: str):
    """The value given for a not yet declared parameter at start-up (`-p name:=value`), of any
    type, or None; the parameter is left undeclared.

    rclpy has no public accessor for its overrides, so the parameter is declared once with
    dynamic typing (which takes an override of any type), read, and undeclared again.
    """
    probe = ParameterDescriptor(dynamic_typing=True)
    value = node.declare_parameter(name, None, probe).value
    node.undeclare_parameter(name)
    return value


def check_choice(choices: Iterable[str]) -> Validator:
    allowed = tuple(choices)
    return lambda v: None if v in allowed else f"must be one of {list(allowed)}, got {v!r}"


def accept_integers_for_doubles(node: Node, double_names: Iterable[str],
                                double_array_names: Iterable[str] = ()) -> None:
    """Register a pre-set callback: INTEGER values for the given double parameters become DOUBLE
    (and INTEGER_ARRAY values for the double arrays become DOUBLE_ARRAY).

    rclpy concatenates the lists returned by several pre-set callbacks, so a node must not
    register another one beside this.
    """
    names, array_names = set(double_names), set(double_array_names)

    def convert(parameters: list[Parameter]) -> list[Parameter]:
        converted = []
        for p in parameters:
            if p.name in names and p.type_ == Parameter.Type.INTEGER:
                p = Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
            elif p.name in array_names and p.type_ == Parameter.Type.INTEGER_ARRAY:
                p = Parameter(p.name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in p.value])
            converted.append(p)
        return converted

    node.add_pre_set_parameters_callback(convert)


def check_finite_in_range(value, low: float, high: float, unit: str = "") -> str | None:
    """None if value is a finite number inside [low, high]; otherwise the reason it is not."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return f"must be a number, got {type(value).__name__} {value!r}"
    if not math.isfinite(value):
        return f"must be finite, got {value}"
    if not low <= value <= high:
        return f"must be within [{low}, {high}]{(' ' + unit) if unit else ''}, got {value}"
    return None


Validator = Callable[[object], "str | None"]


def range_validator(descriptor: ParameterDescriptor) -> Validator | None:
    """The validator of a descriptor's numeric range: the numbers are written once, in the
    descriptor (rclpy checks the range too; this adds the NaN/inf/type reasons in one wording)."""
    if descriptor.floating_point_range:
        r = descriptor.floating_point_range[0]
        return lambda v: check_finite_in_range(v, r.from_value, r.to_value)
    if descriptor.integer_range:
        r = descriptor.integer_range[0]
        return lambda v: (f"must be an integer, got {v!r}" if isinstance(v, bool) or not isinstance(v, int)
                          else check_finite_in_range(v, r.from_value, r.to_value))
    return None


def _same(a, b) -> bool:
    if isinstance(a, list | tuple) or hasattr(a, "tolist"):
        return list(a) == list(b) if b is not None else False
    return type(a) is type(b) and a == b


def validate_changes(node: Node, validators: dict[str, Validator], frozen: dict[str, str] | None = None,
                     on_changed: Callable[[list[Parameter]], None] | None = None):
    """Register the node's on-set callback (and its post-set callback `on_changed`).

    validators: name -> function returning None (accept) or a reason (refuse); a parameter without
    one is checked against its descriptor's range (range_validator).
    frozen: name -> reason why it cannot change right now (refused with that reason); parameters
    that can never change are read_only in their descriptors instead.
    on_changed: called after a successful set with the parameters whose value really changed.
    A parameter set to the value it has is accepted as it is and not passed to on_changed.
    """
    unchanged: set[str] = set()

    def on_set(parameters: list[Parameter]) -> SetParametersResult:
        unchanged.clear()
        for p in parameters:
            if node.has_parameter(p.name) and _same(p.value, node.get_parameter(p.name).value):
                unchanged.add(p.name)
                continue
            if frozen and p.name in frozen:
                return SetParametersResult(successful=False, reason=f"{p.name}: {frozen[p.name]}")
            check = validators.get(p.name)
            if check is None and node.has_parameter(p.name):
                check = range_validator(node.describe_parameter(p.name))
            if check is not None:
                reason = check(p.value)
                if reason is not None:
                    return SetParametersResult(successful=False, reason=f"{p.name} {reason}")
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)
    if on_changed is not None:
        node.add_post_set_parameters_callback(
            lambda parameters: on_changed([p for p in parameters if p.name not in unchanged]))
