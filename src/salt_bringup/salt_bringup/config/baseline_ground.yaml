# Baseline on the ground stages: player -> odometry -> ground_split -> ground_cluster -> baseline_labeler -> writer.
# Every node's parameters, with units in the names. `salt label` fills the bag path,
# LiDAR topics, extrinsics (from /tf_static) and output folder; values given here win.
player:
  ros__parameters:
    rate: 0.0                 # 0 = as fast as the graph goes (lockstep keeps it lossless)
    lockstep: true
    window_frames: 8
    ready_timeout_s: 60.0
    ack_timeout_s: 300.0
    start_delay_s: 0.5
odometry:
  ros__parameters:
    odometry_backend: kiss_icp
    sync_tolerance_ms: 50.0
    max_wait_s: 1.0
    max_pending_frames: 64
    overload_policy: drop_oldest  # live; `salt label` sets block (lockstep) unless --no-lockstep
    max_queued_frames: 8      # drop_oldest: frames waiting here at most, the oldest beyond are dropped
    in_flight_frames: 8      # drop_oldest: unacknowledged by the writer at most (= player window_frames)
    in_flight_timeout_s: 30.0
    max_range_m: 100.0
    min_range_m: 0.5
    voxel_size_m: 1.5
    base_frame: base_link
    odom_frame: odom
    end_timeout_s: 30.0
baseline_labeler:
  ros__parameters:
    input_topic: /salt/scan_split
    ground_source: ground_stages
    ground_labels_topic: /salt/ground_labels
    voxel_size_m: 0.5
    min_cluster_points: 10
    auto_sensor_height: true
    max_range_m: 80.0
    end_timeout_s: 60.0
writer:
  ros__parameters:
    labels_topic: /salt/labels
    write_mcap: true
    write_kitti: true
    end_timeout_s: 120.0
ground_split:
  ros__parameters:
    beams: 64
    sensor_height_m: 0.0
    indoor: false
    end_timeout_s: 30.0
ground_cluster:
  ros__parameters:
    cell_size_m: 0.2
    clusters: 20
    window_cells: 5
    bins: 10
    end_timeout_s: 30.0
