"""rsrl_common.parameters on a real rclpy node (no graph needed): start-up values of any type,
read through rclpy's public API only (no private `_parameter_overrides`)."""
import pytest
import rclpy
from rclpy.node import Node

from rsrl_common.parameters import declare, describe, start_up_value


@pytest.fixture
def node():
    context = rclpy.Context()
    rclpy.init(context=context, args=["--ros-args", "-p", "as_int:=1", "-p", "int_list:=[1, 2]",
                                      "-p", "text:=abc", "-p", "too_big:=9.0"])
    n = Node("parameters_test", context=context)
    yield n
    n.destroy_node()
    rclpy.shutdown(context=context)


def test_an_integer_given_for_a_double_is_taken_as_that_number(node):
    assert declare(node, "as_int", 0.5, describe("d")) == 1.0
    assert declare(node, "int_list", [0.5], describe("d")) == [1.0, 2.0]
    assert node.get_parameter("as_int").type_ == rclpy.Parameter.Type.DOUBLE


def test_a_bad_start_up_value_is_named_in_one_line(node):
    with pytest.raises(SystemExit, match=r"parameter text must be a number, got 'abc'"):
        declare(node, "text", 0.5, describe("d"))
    with pytest.raises(SystemExit, match=r"parameter too_big must be within \[0, 1\], got 9.0"):
        declare(node, "too_big", 0.5, describe("d", float_range=(0, 1)))


def test_start_up_value_reads_any_type_and_leaves_the_parameter_undeclared(node):
    assert start_up_value(node, "text") == "abc"
    assert start_up_value(node, "int_list") == [1, 2]
    assert start_up_value(node, "not_given") is None
    assert not node.has_parameter("text") and not node.has_parameter("not_given")
    assert declare(node, "text", "default", describe("s")) == "abc"   # still declarable afterwards
