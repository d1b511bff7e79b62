"""Parameter specs refuse bad values with the parameter's name."""

import pytest

from salt_common.params import ParameterValueError, ParamSpec


def test_range_and_type_errors_name_the_parameter():
    spec = ParamSpec("voxel_size_m", 0.2, "voxel edge", min_value=0.01, max_value=5.0)
    assert spec.validate(1, "superframe") == 1.0
    with pytest.raises(ParameterValueError, match=r"'superframe.voxel_size_m': -1.0 is below the minimum"):
        spec.validate(-1.0, "superframe")
    with pytest.raises(ParameterValueError, match=r"'superframe.voxel_size_m': expected float, got str"):
        spec.validate("big", "superframe")


def test_choices_and_lists():
    backend = ParamSpec("backend", "kiss_icp", "estimator", choices=("kiss_icp", "none"))
    with pytest.raises(ParameterValueError, match="not one of"):
        backend.validate("icp")
    scales = ParamSpec("scales", [0.0], "per lidar", min_value=0.0)
    assert scales.validate([1.0, 2.0]) == [1.0, 2.0]
    with pytest.raises(ParameterValueError, match="below the minimum"):
        scales.validate([1.0, -2.0])
    with pytest.raises(ParameterValueError, match="expected int, got bool"):
        ParamSpec("n", 3, "count").validate(True)


def test_declared_on_a_real_node():
    import rclpy
    from rclpy.node import Node

    from salt_common.params import declare_parameters

    context = rclpy.Context()
    rclpy.init(context=context, args=["x", "--ros-args", "-p", "n:=-4"])
    try:
        node = Node("spec_test", context=context)
        with pytest.raises(ParameterValueError, match=r"parameter 'spec_test.n'.*out of range"):
            declare_parameters(node, [ParamSpec("n", 3, "count", min_value=0, max_value=10)])
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_an_empty_list_default_is_declared_and_a_list_overrides_it():
    """rclpy refuses a typed declaration with dynamic typing: an empty-list default needs its type."""
    import rclpy
    from rclpy.node import Node

    from salt_common.params import declare_parameters

    context = rclpy.Context()
    rclpy.init(context=context, args=["x", "--ros-args", "-p", "given:=['/a', '/b']"])
    try:
        node = Node("empty_list_test", context=context)
        values = declare_parameters(node, [ParamSpec("empty", [], "nothing yet"), ParamSpec("given", [], "two")])
        assert values == {"empty": [], "given": ["/a", "/b"]}
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
