"""The wire contracts of ``salt_msgs`` as numpy-typed constants (no rclpy).

The values are defined once, as constants of the messages that carry them (``salt_msgs/msg/*.msg``);
this module only gives them the numpy types the cores compare arrays with, under one name each.
"""

from __future__ import annotations

import numpy as np

from salt_msgs.msg import PointLabels, Scan, Superframe

__all__ = [
    "CEILING_ID",
    "FIRST_CAMERA_OBJECT_ID",
    "FIRST_OBJECT_ID",
    "MAX_SEGMENT_ID",
    "NO_VOXEL",
    "OBJECT_ID_BASE",
    "POINT_CEILING",
    "POINT_GROUND",
    "POINT_OBJECT",
    "UNCLUSTERED_GROUND_ID",
    "UNLABELLED",
    "UNSEGMENTED_OBJECT_ID",
]

#: voxel index of "no voxel": ``Superframe.point_voxel`` of a ground point, ``PseudoImage.voxel_index`` of
#: an empty pixel
NO_VOXEL = np.uint32(Superframe.NO_VOXEL)

#: values of the uint8 point field ``ground`` of a split ``Scan``
POINT_OBJECT = np.uint8(Scan.POINT_OBJECT)
POINT_GROUND = np.uint8(Scan.POINT_GROUND)
POINT_CEILING = np.uint8(Scan.POINT_CEILING)

#: the segment id space of ``PointLabels`` (encoding "segment_id"): ground ids below OBJECT_ID_BASE
UNLABELLED = int(PointLabels.UNLABELLED)
CEILING_ID = int(PointLabels.CEILING_ID)
UNCLUSTERED_GROUND_ID = int(PointLabels.UNCLUSTERED_GROUND_ID)
OBJECT_ID_BASE = int(PointLabels.OBJECT_ID_BASE)
UNSEGMENTED_OBJECT_ID = int(PointLabels.UNSEGMENTED_OBJECT_ID)
FIRST_OBJECT_ID = int(PointLabels.FIRST_OBJECT_ID)
FIRST_CAMERA_OBJECT_ID = int(PointLabels.FIRST_CAMERA_OBJECT_ID)
MAX_SEGMENT_ID = int(PointLabels.MAX_SEGMENT_ID)
