"""The run's parameter file: a user's --params merged over the graph's, nested groups key by key."""

from salt_bringup.params_file import merge_params


def test_nested_groups_merge_key_by_key():
    graph = {"ground_cluster": {"method": "regions", "regions": {"min_region_points": 200, "step_scale_m": 0.1}},
             "writer": {"write_mcap": True}}
    user = {"ground_cluster": {"regions": {"min_region_points": 100}}, "player": {"rate": 2.0}}
    merged = merge_params(graph, user)
    assert merged["ground_cluster"] == {"method": "regions",
                                        "regions": {"min_region_points": 100, "step_scale_m": 0.1}}
    assert merged["writer"] == {"write_mcap": True} and merged["player"] == {"rate": 2.0}
    assert graph["ground_cluster"]["regions"]["min_region_points"] == 200  # inputs untouched


def test_a_value_replaces_a_group_and_a_group_a_value():
    merged = merge_params({"n": {"a": {"x": 1}, "b": 2}}, {"n": {"a": 5, "b": {"y": 3}}})
    assert merged == {"n": {"a": 5, "b": {"y": 3}}}
