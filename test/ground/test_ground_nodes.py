"""Ground node parameters: declared with ranges, bad values refused with their name."""

import pytest

from salt_common.params import ParameterValueError
from salt_common.wire import CEILING_ID
from salt_ground import ground_cluster_node, ground_split_node


def defaults(specs) -> dict:
    return {spec.name: spec.default for spec in specs}


def spec(specs, name):
    return next(s for s in specs if s.name == name)


def test_every_parameter_has_a_description():
    for specs in (ground_split_node.PARAMS, ground_cluster_node.PARAMS):
        assert all(s.description for s in specs)
        for s in specs:
            s.validate(s.default, "node")  # defaults are valid


def test_split_parameters():
    config = ground_split_node.stage_config(defaults(ground_split_node.PARAMS))
    assert config.preset.max_range_m == 80.0 and not config.indoor
    sparse = ground_split_node.stage_config({**defaults(ground_split_node.PARAMS), "beams": 16,
                                             "indoor": True, "sensor_height_m": 0.8})
    assert sparse.preset.num_min_pts == 5 and sparse.preset.max_range_m == 50.0 and sparse.indoor
    assert sparse.flat_band_m == 0.1  # the core applies the flat band indoors only
    with pytest.raises(ParameterValueError, match="'ground_split.beams'.*below the minimum"):
        spec(ground_split_node.PARAMS, "beams").validate(0, "ground_split")
    with pytest.raises(ParameterValueError, match="'ground_split.indoor': expected bool"):
        spec(ground_split_node.PARAMS, "indoor").validate("yes", "ground_split")
    with pytest.raises(ValueError, match="max_range_m"):
        ground_split_node.stage_config({**defaults(ground_split_node.PARAMS), "min_range_m": 30.0,
                                        "max_range_m": 20.0})


def test_cluster_parameters():
    config = ground_cluster_node.cmeans_config(defaults(ground_cluster_node.PARAMS))
    assert (config.clusters, config.window_cells, config.bins, config.cell_size_m) == (20, 5, 10, 0.2)
    big = ground_cluster_node.cmeans_config({**defaults(ground_cluster_node.PARAMS), "clusters": 600})
    assert big.min_fit_cells >= 600
    with pytest.raises(ValueError, match="window_cells=4: must be odd"):
        ground_cluster_node.cmeans_config({**defaults(ground_cluster_node.PARAMS), "window_cells": 4})
    with pytest.raises(ParameterValueError, match="'ground_cluster.clusters'.*below the minimum"):
        spec(ground_cluster_node.PARAMS, "clusters").validate(1, "ground_cluster")


def test_segment_labels():
    import numpy as np

    ground = np.array([0, 1, 2, 1, 0], np.uint8)
    labels = ground_cluster_node.segment_labels(ground, np.array([3, 7], np.uint32))
    np.testing.assert_array_equal(labels, [0, 3, CEILING_ID, 7, 0])


@pytest.mark.parametrize("module,argument,name", [
    (ground_split_node, "beams:=0", "ground_split.beams"),
    (ground_split_node, "indoor:=maybe", "ground_split.indoor"),
    (ground_cluster_node, "clusters:=1", "ground_cluster.clusters"),
])
def test_main_refuses_a_bad_parameter_at_start(module, argument, name, capsys):
    assert module.main(["node", "--ros-args", "-p", argument]) == 2
    assert name in capsys.readouterr().err


def test_region_parameters():
    """method=regions (default) reads regions.* into GroundRegionConfig; a bad one is refused by name."""
    values = defaults(ground_cluster_node.PARAMS)
    assert values["method"] == "regions"
    config = ground_cluster_node.region_config(values)
    assert config.cell_size_m == 0.2 and config.max_regions == 996
    assert {s.name for s in ground_cluster_node.PARAMS} >= {f"regions.{n}" for n in ("merge_scale", "vote_cap")}
    with pytest.raises(ValueError, match="regions.intensity_window_cells"):
        ground_cluster_node.region_config({**values, "regions.intensity_window_cells": 4})
    with pytest.raises(ParameterValueError, match="'ground_cluster.method'"):
        spec(ground_cluster_node.PARAMS, "method").validate("kmeans", "ground_cluster")


@pytest.mark.parametrize("argument,named,hint", [
    ("regions.min_region_point:=100", "ground_cluster.regions.min_region_point", "regions.min_region_points"),
    ("cluster:=30", "ground_cluster.cluster", "clusters"),
])
def test_a_parameter_the_node_does_not_have_is_refused_with_the_nearest_name(argument, named, hint, capsys):
    """rclpy ignores parameters a node never declares: a misspelt one would run with the default."""
    assert ground_cluster_node.main(["node", "--ros-args", "-p", argument]) == 2
    err = capsys.readouterr().err
    assert f"'{named}'" in err and f"did you mean '{hint}'" in err
