"""The writer's live topics (/salt/labeled_cloud, /salt/labels/<lidar>) reach a listener; the bag has
them whether anyone listens or not."""


import numpy as np
from ros_helpers import spin_until


def test_writer_publishes_labels_and_labeled_cloud_to_a_listener(tmp_path):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from sensor_msgs.msg import PointCloud2
    from std_msgs.msg import Header

    from salt_aggregation.merge import MERGED_DTYPE
    from salt_bringup.domain import DomainLease
    from salt_bringup.writer_node import WriterNode
    from salt_common.bag import read_messages
    from salt_common.pointcloud import pointcloud2_to_array, structured
    from salt_common.ros_msgs import ns_to_time, to_ros_pointcloud2, u32_array
    from salt_common.ros_stage import data_qos
    from salt_msgs.msg import PointLabels, Scan

    topic = "/lidar/hdl64/points"

    def scan(index: int) -> Scan:
        header = Header(frame_id="base_link", stamp=ns_to_time(1_000_000_000 * (index + 1)))
        points = np.zeros(50, MERGED_DTYPE)
        points["x"] = np.arange(50, dtype=np.float32) + 1.0
        points["point_index"] = np.arange(50)
        raw_points = structured(x=points["x"], y=points["y"], z=points["z"], intensity=points["intensity"])
        raw = to_ros_pointcloud2(raw_points, Header(frame_id="hdl64", stamp=header.stamp))
        return Scan(header=header, frame_index=index, cloud=to_ros_pointcloud2(points, header), source_topics=[topic],
                    source_stamps=[header.stamp], source_point_counts=[50], raw_clouds=[raw], odom_frame_id="odom",
                    pose_valid=True)

    def labels(index: int) -> PointLabels:
        return PointLabels(frame_index=index, encoding="segment_id",
                           labels=u32_array(np.full(50, index + 7, np.uint32)))

    lease = DomainLease()
    rclpy.init(args=["salt", "--ros-args", "-p", f"out_dir:={tmp_path / 'run'}", "-p", "write_kitti:=false",
                     "-p", "end_timeout_s:=0.0", "-p", f"lidar_topics:=['{topic}']"], domain_id=lease.domain_id)
    try:
        writer = WriterNode()
        probe = Node("probe")
        clouds, label_msgs = [], []
        probe.create_subscription(PointCloud2, "/salt/labeled_cloud", clouds.append, data_qos(8))
        probe.create_subscription(PointLabels, "/salt/labels/hdl64", label_msgs.append, data_qos())
        executor = SingleThreadedExecutor()
        executor.add_node(writer)
        executor.add_node(probe)

        # the labels publisher of a LiDAR named in lidar_topics exists before the first frame
        spin_until(executor, lambda: writer.cloud_pub.get_subscription_count() >= 1
                   and writer.label_pubs["/salt/labels/hdl64"].get_subscription_count() >= 1)
        writer.on_scan(scan(0))
        writer.on_labels(labels(0))
        spin_until(executor, lambda: any(m.frame_index == 0 for m in label_msgs))
        writer.on_scan(scan(1))
        writer.on_labels(labels(1))
        spin_until(executor, lambda: len(clouds) == 2 and any(m.frame_index == 1 for m in label_msgs))
        assert pointcloud2_to_array(clouds[1], "/salt/labeled_cloud")["label"].tolist() == [8] * 50
        frame_1 = next(m for m in label_msgs if m.frame_index == 1)
        assert list(frame_1.labels) == [8] * 50 and frame_1.source_topic == topic
        probe.destroy_node()
        spin_until(executor, lambda: writer.cloud_pub.get_subscription_count() == 0)
        writer.on_scan(scan(2))  # nobody listens: written to the bag only
        writer.on_labels(labels(2))
        writer.destroy_node()
    finally:
        rclpy.shutdown()
        lease.release()
    in_bag = [t for t, _, _, _ in read_messages(tmp_path / "run" / "labels.mcap")]
    assert in_bag.count("/salt/labeled_cloud") == 3 and in_bag.count("/salt/labels/hdl64") == 3
