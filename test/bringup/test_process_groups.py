"""Which nodes share a process (`salt label --group`)."""

import pytest

from salt_bringup.graph import GRAPHS
from salt_bringup.runner import nodes_to_start, process_groups


def names(groups) -> list[list[str]]:
    return [[spec.name for spec in group] for group in groups]


def test_salt_graph_groups_its_light_stages_by_default():
    graph = GRAPHS["salt"]
    specs = nodes_to_start(graph, with_player=True)
    assert names(process_groups(graph, specs)) == [
        ["ground_split", "ground_cluster", "superframe"], ["odometry"], ["pseudo_camera"], ["segmentation"],
        ["writer"], ["player"]]
    every = names(process_groups(graph, specs, ["none"]))
    assert every == [[spec.name] for spec in specs]  # one process per node
    custom = names(process_groups(graph, specs, ["odometry, ground_split", "superframe,pseudo_camera"]))
    assert custom[:2] == [["odometry", "ground_split"], ["superframe", "pseudo_camera"]]
    assert sorted(n for g in custom for n in g) == sorted(spec.name for spec in specs)  # each node once


def test_a_remote_node_leaves_its_group_and_bad_groups_are_refused():
    graph = GRAPHS["salt"]
    specs = nodes_to_start(graph, with_player=True, remote=("ground_cluster",))
    assert names(process_groups(graph, specs))[0] == ["ground_split", "superframe"]
    with pytest.raises(ValueError, match="not a node"):
        process_groups(graph, specs, ["ground_split,nope"])
    with pytest.raises(ValueError, match="process of its own"):
        process_groups(graph, specs, ["segmentation,writer"])
    with pytest.raises(ValueError, match="in two groups"):
        process_groups(graph, specs, ["ground_split,superframe", "superframe,pseudo_camera"])
    assert names(process_groups(GRAPHS["baseline"], nodes_to_start(GRAPHS["baseline"], True))) == [
        ["odometry"], ["baseline_labeler"], ["writer"], ["player"]]
