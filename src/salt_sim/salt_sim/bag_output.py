"""Writing simulated frames: rosbag2 (MCAP / sqlite3) and a SemanticKITTI sequence folder.

Topics (doc/CONVENTIONS.md): ``/lidar/<name>/points`` (PointCloud2, sensor frame),
``/gt/<name>/labels`` (salt_msgs/PointLabels, semantic_kitti encoding, 1:1 with the
cloud), ``/gt/pose`` (PoseStamped, base_link in world), ``/tf_static`` (extrinsics,
written once first), ``/imu`` (sensor_msgs/Imu in base_link, 100 Hz). With a camera
(``--camera``): ``/camera/<name>/image_raw`` (sensor_msgs/Image rgb8) and
``/camera/<name>/camera_info`` (sensor_msgs/CameraInfo, plumb_bob), both stamped with the
frame's stamp and in frame ``camera_<name>_optical``, whose pose in base_link is on
``/tf_static`` (parent base_link, child the optical frame: T_base_camera, which maps camera
coordinates to base_link coordinates).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np

from salt_common import semantic_kitti as sk
from salt_common.bag import BagWriter, resolve_storage
from salt_common.transforms import matrix_to_quaternion
from salt_common.typestore import make_header, make_point_labels, make_pointcloud2, msg_class, pose_msg
from salt_sim.camera import CameraFrame, MountedCamera, image_topic, info_topic
from salt_sim.sensors import MountedLidar
from salt_sim.simulate import START_NS, Frame

POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
POINT_LABELS = "salt_msgs/msg/PointLabels"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
IMU = "sensor_msgs/msg/Imu"
IMAGE = "sensor_msgs/msg/Image"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
BASE_FRAME = "base_link"
WORLD_FRAME = "world"


def cloud_topic(name: str) -> str:
    return f"/lidar/{name}/points"


def label_topic(name: str) -> str:
    return f"/gt/{name}/labels"


def open_bag_writer(path: str | Path, storage: str | None, compression: str) -> BagWriter:
    """A BagWriter; ``compression`` is for MCAP chunks, so a sqlite3 bag is written uncompressed."""
    mcap = resolve_storage(path, storage) == "mcap"
    return BagWriter(path, storage=storage, compression=compression if mcap else "none")


def _vector3(values: np.ndarray):
    return msg_class("geometry_msgs/msg/Vector3")(x=float(values[0]), y=float(values[1]), z=float(values[2]))


def tf_static_msg(rig: list[MountedLidar], stamp_ns: int, cameras: list[MountedCamera] = ()):
    transforms = []
    for sensor in [*rig, *cameras]:
        qx, qy, qz, qw = matrix_to_quaternion(sensor.extrinsic[:3, :3])
        child = sensor.frame_id if isinstance(sensor, MountedCamera) else sensor.name
        transforms.append(msg_class("geometry_msgs/msg/TransformStamped")(
            header=make_header(stamp_ns, BASE_FRAME), child_frame_id=child,
            transform=msg_class("geometry_msgs/msg/Transform")(
                translation=_vector3(sensor.extrinsic[:3, 3]),
                rotation=msg_class("geometry_msgs/msg/Quaternion")(x=qx, y=qy, z=qz, w=qw))))
    return msg_class(TF_MESSAGE)(transforms=transforms)


def image_msg(frame: CameraFrame):
    height, width, _ = frame.image.shape
    return msg_class(IMAGE)(header=make_header(frame.stamp_ns, frame.frame_id), height=height, width=width,
                            encoding="rgb8", is_bigendian=0, step=3 * width,
                            data=np.ascontiguousarray(frame.image).reshape(-1))


def camera_info_msg(camera: MountedCamera, stamp_ns: int):
    """CameraInfo of the unrectified image: K, plumb_bob D, R = identity, P = [K | 0]."""
    model = camera.model
    projection = np.hstack([model.K, np.zeros((3, 1))])
    roi = msg_class("sensor_msgs/msg/RegionOfInterest")(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    return msg_class(CAMERA_INFO)(
        header=make_header(stamp_ns, camera.frame_id), height=model.height, width=model.width,
        distortion_model="plumb_bob", d=model.D.copy(), k=model.K.reshape(-1).copy(),
        r=np.eye(3).reshape(-1), p=projection.reshape(-1), binning_x=0, binning_y=0, roi=roi)


def imu_msg(stamp_ns: int, orientation: np.ndarray, angular_velocity: np.ndarray, linear_acceleration: np.ndarray):
    qx, qy, qz, qw = matrix_to_quaternion(orientation)
    return msg_class(IMU)(
        header=make_header(stamp_ns, BASE_FRAME),
        orientation=msg_class("geometry_msgs/msg/Quaternion")(x=qx, y=qy, z=qz, w=qw),
        orientation_covariance=np.diag([1e-4, 1e-4, 1e-4]).reshape(-1).astype(np.float64),
        angular_velocity=_vector3(angular_velocity),
        angular_velocity_covariance=np.diag([4e-6] * 3).reshape(-1).astype(np.float64),
        linear_acceleration=_vector3(linear_acceleration),
        linear_acceleration_covariance=np.diag([4e-4] * 3).reshape(-1).astype(np.float64),
    )


def merged_scan(frame: Frame) -> tuple[np.ndarray, np.ndarray]:
    """(N, 4) float32 x y z intensity in base_link and uint32 labels: LiDARs sorted by
    name (= topic order), each cloud's points in cloud order."""
    xyzi, labels = [], []
    for sensor in sorted(frame.sensors, key=lambda s: s.name):
        pts = sensor.points
        local = np.stack([pts["x"], pts["y"], pts["z"]], axis=1).astype(np.float64)
        base = local @ sensor.extrinsic[:3, :3].T + sensor.extrinsic[:3, 3]
        xyzi.append(np.column_stack([base, pts["intensity"]]).astype(np.float32))
        labels.append(sensor.labels)
    if not xyzi:
        return np.zeros((0, 4), np.float32), np.zeros(0, np.uint32)
    return np.concatenate(xyzi), np.concatenate(labels)


def write_outputs(frames: Iterable[Frame], rig: list[MountedLidar], out: str | Path | None,
                  storage: str | None = None, kitti_dir: str | Path | None = None, compression: str = "zstd",
                  progress=None, first_stamp_ns: int = START_NS, cameras: list[MountedCamera] = ()) -> dict:
    """Write every frame to the bag (and the SemanticKITTI folder); returns a summary.
    ``cameras``: the mounted cameras whose images the frames carry (their extrinsics go on /tf_static)."""
    summary = {"frames": 0, "points": {s.name: 0 for s in rig}, "imu": 0}
    if cameras:
        summary["images"] = {c.name: 0 for c in cameras}
    by_name = {c.name: c for c in cameras}
    poses, stamps = [], []
    writer = open_bag_writer(out, storage, compression) if out is not None else None
    try:
        if writer is not None:
            writer.__enter__()
            writer.write("/tf_static", TF_MESSAGE, first_stamp_ns, tf_static_msg(rig, first_stamp_ns, cameras))
        for frame in frames:
            if writer is not None:
                pose = msg_class(POSE_STAMPED)(header=make_header(frame.stamp_ns, WORLD_FRAME),
                                               pose=pose_msg(frame.pose))
                writer.write("/gt/pose", POSE_STAMPED, frame.stamp_ns, pose)
                for sensor in frame.sensors:
                    cloud = make_pointcloud2(sensor.points, sensor.stamp_ns, sensor.name)
                    writer.write(cloud_topic(sensor.name), POINTCLOUD2, sensor.stamp_ns, cloud)
                    labels = make_point_labels(sensor.labels, sensor.stamp_ns, sensor.name, frame.index,
                                               cloud_topic(sensor.name), "semantic_kitti")
                    writer.write(label_topic(sensor.name), POINT_LABELS, sensor.stamp_ns, labels)
                for image in frame.cameras:
                    writer.write(image_topic(image.name), IMAGE, image.stamp_ns, image_msg(image))
                    writer.write(info_topic(image.name), CAMERA_INFO, image.stamp_ns,
                                 camera_info_msg(by_name[image.name], image.stamp_ns))
                for sample in frame.imu:
                    writer.write("/imu", IMU, sample.stamp_ns, imu_msg(sample.stamp_ns, sample.orientation,
                                                                       sample.angular_velocity,
                                                                       sample.linear_acceleration))
            if kitti_dir is not None:
                xyzi, labels = merged_scan(frame)
                sk.write_scan(kitti_dir, frame.index, xyzi)
                sk.write_labels(kitti_dir, frame.index, labels)
            poses.append(frame.pose)
            stamps.append(frame.stamp_ns)
            summary["frames"] += 1
            summary["imu"] += len(frame.imu)
            for sensor in frame.sensors:
                summary["points"][sensor.name] += len(sensor.points)
            for image in frame.cameras:
                summary["images"][image.name] += 1
            if progress is not None:
                progress(frame)
    finally:
        if writer is not None:
            writer.close()
    if kitti_dir is not None and poses:
        # KITTI convention: poses relative to the first frame (the first is the identity).
        first_inv = np.linalg.inv(poses[0])
        sk.write_poses(kitti_dir, np.stack([first_inv @ p for p in poses]))
        sk.write_calib(kitti_dir)
        sk.write_times(kitti_dir, (np.asarray(stamps, dtype=np.int64) - stamps[0]) / 1e9)
    return summary
