"""Tiny SemanticKITTI folders and bags for the salt_eval tests (written with salt_common)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from salt_common import semantic_kitti
from salt_common.bag import BagWriter
from salt_common.pointcloud import structured
from salt_common.typestore import (
    make_header,
    make_point_labels,
    make_pointcloud2,
    msg_class,
)

CAR, ROAD = 10, 40
N_FRAMES = 3


def frame_arrays(index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """xyz, GT label (SemanticKITTI), predicted segment ids: a car (60 pts) on road (140)."""
    rng = np.random.default_rng(index)
    xyz = rng.uniform(-20, 20, size=(200, 3)).astype(np.float32)
    semantic = np.r_[np.full(60, CAR), np.full(140, ROAD)]
    instance = np.r_[np.full(60, 3), np.zeros(140, int)]
    pred = np.r_[np.full(60, 7), np.full(70, 1), np.full(70, 2)].astype(np.uint32)
    return xyz, semantic_kitti.encode_label(semantic, instance), pred


def write_kitti(tmp_path: Path, nan_in_gt: bool = False) -> tuple[Path, Path]:
    run = tmp_path / "run"
    seq = run / "semantic_kitti" / "sequences" / "00"
    gt_seq = tmp_path / "gt" / "sequences" / "00"
    poses = []
    for i in range(N_FRAMES):
        xyz, gt, pred = frame_arrays(i)
        xyzi = np.c_[xyz, np.ones(len(xyz), np.float32)]
        semantic_kitti.write_scan(seq, i, xyzi)
        semantic_kitti.write_labels(seq, i, pred, folder="presegments")
        if nan_in_gt:  # the simulator keeps dropouts as NaN rows; the run drops them
            xyzi = np.r_[xyzi, np.full((5, 4), np.nan, np.float32)]
            gt = np.r_[gt, np.zeros(5, np.uint32)]
        semantic_kitti.write_scan(gt_seq, i, xyzi)
        semantic_kitti.write_labels(gt_seq, i, gt)
        pose = np.eye(4)
        pose[0, 3] = 2.0 * i
        poses.append(pose)
    semantic_kitti.write_poses(seq, np.array(poses))
    return run, gt_seq


def write_bags(tmp_path: Path, gt_name: str = "sim.mcap") -> tuple[Path, Path]:
    """A simulated bag (clouds, /gt labels, tf_static, /gt/pose) and a run's labels.mcap.

    ``gt_name`` without a .mcap/.db3 suffix gives a rosbag2 folder (metadata.yaml)."""
    gt_bag, run = tmp_path / gt_name, tmp_path / "run"
    run.mkdir()
    tf_type, pose_type = "tf2_msgs/msg/TFMessage", "geometry_msgs/msg/PoseStamped"
    Transform = msg_class("geometry_msgs/msg/TransformStamped")
    with BagWriter(gt_bag) as sim, BagWriter(run / "labels.mcap") as out:
        tf = Transform(header=make_header(0, "base_link"), child_frame_id="top",
                       transform=msg_class("geometry_msgs/msg/Transform")(
                           translation=msg_class("geometry_msgs/msg/Vector3")(x=0.0, y=0.0, z=1.5),
                           rotation=msg_class("geometry_msgs/msg/Quaternion")(x=0.0, y=0.0, z=0.0, w=1.0)))
        sim.write("/tf_static", tf_type, 0, msg_class(tf_type)(transforms=[tf]))
        for i in range(N_FRAMES):
            stamp = 1_000_000_000 + i * 100_000_000
            xyz, gt, pred = frame_arrays(i)
            cloud = make_pointcloud2(structured(x=xyz[:, 0], y=xyz[:, 1], z=xyz[:, 2]), stamp, "top")
            sim.write("/lidar/top/points", "sensor_msgs/msg/PointCloud2", stamp, cloud)
            sim.write("/gt/top/labels", "salt_msgs/msg/PointLabels", stamp,
                      make_point_labels(gt, stamp, "top", i, "/lidar/top/points", "semantic_kitti"))
            Pose = msg_class(pose_type)
            pose = Pose(header=make_header(stamp, "world"), pose=msg_class("geometry_msgs/msg/Pose")(
                position=msg_class("geometry_msgs/msg/Point")(x=float(i), y=0.0, z=0.0),
                orientation=msg_class("geometry_msgs/msg/Quaternion")(x=0.0, y=0.0, z=0.0, w=1.0)))
            sim.write("/gt/pose", pose_type, stamp, pose)
            if i == 2:
                continue  # the run skipped this frame
            out.write("/salt/labels/top", "salt_msgs/msg/PointLabels", stamp,
                      make_point_labels(pred, stamp, "top", i, "/lidar/top/points", "segment_id"))
    return gt_bag, run
