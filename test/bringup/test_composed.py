"""`salt label --composed` (the salt graph's stage cores in one process, frames handed over in memory) labels
the demo bags byte for byte as the multi-process graph does, writes the same run folder, and refuses by name
the options it has no use for."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from salt_common.params import ParameterValueError, ParamSpec, values_from_mapping

BAGS = Path(__file__).resolve().parents[2] / "bags"


def salt(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "salt_bringup.cli", *args], capture_output=True, text=True,
                          timeout=timeout)


def label_files(run: Path) -> dict[str, bytes]:
    """Every SemanticKITTI .label file of a run (labels/ and presegments/), by path in the run."""
    root = run / "semantic_kitti" / "sequences"
    return {str(path.relative_to(root)): path.read_bytes() for path in sorted(root.rglob("*.label"))}


@pytest.mark.parametrize(("bag", "options"), [("urban64.mcap", []), ("campus3.mcap", []),
                                              ("indoor16.mcap", ["--indoor"])])
def test_composed_labels_are_byte_identical_to_the_graph(tmp_path, bag, options):
    assert (BAGS / bag).exists(), f"demo bag {bag} missing: the demo bags are part of the repository"
    graph, composed = tmp_path / "graph", tmp_path / "composed"
    result = salt("label", str(BAGS / bag), "--out", str(graph), *options)
    assert result.returncode == 0, result.stderr[-3000:]
    result = salt("label", str(BAGS / bag), "--out", str(composed), "--composed", *options)
    assert result.returncode == 0, result.stderr[-3000:]
    expected, got = label_files(graph), label_files(composed)
    assert expected and sorted(got) == sorted(expected)
    assert [name for name in expected if got[name] != expected[name]] == []
    sequence = "semantic_kitti/sequences/00"
    for name in ("poses.txt", "times.txt"):
        assert (composed / sequence / name).read_text() == (graph / sequence / name).read_text()
    run, reference = (json.loads((folder / "run.json").read_text()) for folder in (composed, graph))
    assert run["complete"] and run["mode"] == "composed"
    assert (run["frames_in"], run["frames_out"]) == (reference["frames_in"], reference["frames_out"])
    assert run["player_messages"] == reference["player_messages"]
    assert set(run["stage_ms_median"]) == set(reference["stage_ms_median"])
    assert (composed / "labels.mcap").stat().st_size > 0 and (composed / "params.yaml").exists()


@pytest.mark.parametrize("option", [["--remote", "segmentation"], ["--rate", "2"], ["--group", "none"],
                                    ["--graph", "baseline"]])
def test_composed_names_the_options_it_does_not_support(tmp_path, option):
    result = salt("label", str(BAGS / "urban64.mcap"), "--out", str(tmp_path / "run"), "--composed", *option,
                  timeout=120)
    assert result.returncode == 2
    assert "--composed" in result.stderr and (option[0] in result.stderr or option[1] in result.stderr)
    assert not (tmp_path / "run").exists()


def test_parameters_resolve_as_the_nodes_declare_them():
    specs = [ParamSpec("window_frames", 7, "", min_value=1, max_value=99), ParamSpec("fusion.use_4d_nms", True, ""),
             ParamSpec("voxel_size_m", 0.5, "", min_value=0.0)]
    values = values_from_mapping(specs, {"window_frames": 9, "fusion": {"use_4d_nms": False}, "voxel_size_m": 1,
                                         "ready_links": [""]}, "superframe", frozenset({"ready_links"}))
    assert values == {"window_frames": 9, "fusion.use_4d_nms": False, "voxel_size_m": 1.0}
    with pytest.raises(ParameterValueError, match="did you mean 'window_frames'"):
        values_from_mapping(specs, {"window_frame": 3}, "superframe")
    with pytest.raises(ParameterValueError, match="superframe.window_frames"):
        values_from_mapping(specs, {"window_frames": 0}, "superframe")


def test_a_pose_comes_back_as_the_message_gives_it():
    from salt_bringup.composed import wire_pose
    from salt_common.ros_msgs import matrix_to_pose
    from salt_common.transforms import pose_msg_to_matrix, xyzquat_to_matrix

    pose = xyzquat_to_matrix([1.5, -2.25, 0.125, 0.01, -0.02, 0.3, 0.95])
    pose[:3, :3] += 1e-9  # off the rotations a quaternion gives exactly
    np.testing.assert_array_equal(wire_pose(pose), pose_msg_to_matrix(matrix_to_pose(pose)))
