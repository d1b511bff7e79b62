"""The wire contracts live in salt_msgs once; every stage reads them from there."""

import subprocess
from pathlib import Path

import numpy as np

from salt_common import wire
from salt_msgs.msg import PointLabels, Scan, Superframe

ROOT = Path(__file__).resolve().parents[2]


def test_id_space_is_ordered_and_typed():
    assert wire.UNLABELLED == 0 < wire.CEILING_ID < wire.UNCLUSTERED_GROUND_ID < wire.OBJECT_ID_BASE
    assert wire.UNSEGMENTED_OBJECT_ID == wire.OBJECT_ID_BASE < wire.FIRST_OBJECT_ID <= wire.MAX_SEGMENT_ID
    assert wire.MAX_SEGMENT_ID < wire.NO_VOXEL == np.iinfo(np.uint32).max
    assert wire.NO_VOXEL.dtype == np.uint32 and wire.POINT_GROUND.dtype == np.uint8
    assert (wire.POINT_OBJECT, wire.POINT_GROUND, wire.POINT_CEILING) == (
        Scan.POINT_OBJECT, Scan.POINT_GROUND, Scan.POINT_CEILING)
    assert (wire.OBJECT_ID_BASE, wire.NO_VOXEL) == (PointLabels.OBJECT_ID_BASE, Superframe.NO_VOXEL)


def test_no_stage_defines_a_sentinel_or_the_id_base_again():
    """A second definition drifts (the ceiling id was 998 in one chain and clusters + 1 in the other)."""
    found = subprocess.run(
        ["grep", "-rnE", r"(= *np\.uint32\(0x[fF]{8}\)|!= *0x[fF]{8}\b|== *0x[fF]{8}\b|OBJECT_ID_BASE *= *[0-9])",
         "--include=*.py", "src"], cwd=ROOT, capture_output=True, text=True).stdout
    assert found == "", f"define wire constants in salt_msgs (salt_common.wire), not here:\n{found}"
