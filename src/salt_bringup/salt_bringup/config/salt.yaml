# SALT-ROS graph: player -> odometry -> ground_split -> {ground_cluster, superframe -> pseudo_camera}
#                 -> segmentation -> writer.  Units are in the parameter names.
player:
  ros__parameters:
    rate: 0.0                 # 0 = as fast as the graph goes (lockstep keeps it lossless)
    lockstep: true
    # > superframe half-window (3) + segmentation window (10) + frames being processed: 13 frames wait in
    # those windows, the rest keep the stages busy. With 24 a 1,000-frame urban run waited on the window,
    # not on the CPU (3.05 frames/s); 36: 4.95 frames/s, peak RSS 3.5 GiB; 48: 5.2, 3.9 GiB (BENCHMARKS.md)
    window_frames: 36
    ready_timeout_s: 120.0
    ack_timeout_s: 600.0
    start_delay_s: 0.5
odometry:
  ros__parameters:
    odometry_backend: kiss_icp
    sync_tolerance_ms: 50.0
    max_wait_s: 1.0
    max_pending_frames: 64
    overload_policy: drop_oldest  # live; `salt label` sets block (lockstep) unless --no-lockstep
    max_queued_frames: 8      # drop_oldest: frames waiting here at most, the oldest beyond are dropped
    in_flight_frames: 36      # drop_oldest: unacknowledged by the writer at most (= player window_frames)
    in_flight_timeout_s: 30.0
    max_range_m: 100.0
    min_range_m: 0.5
    voxel_size_m: 1.5
    base_frame: base_link
    odom_frame: odom
    end_timeout_s: 60.0
ground_split:
  ros__parameters:
    # defaults, descriptions and bounds: salt_ground.ground_split.GroundSplitConfig (beams picks the
    # Patchwork++ presets; `salt label` sets beams and sensor_height_m from the bag); set here what differs
    end_timeout_s: 60.0
ground_cluster:
  ros__parameters:
    # method: regions (the default): graph segmentation that stops at class borders (per-beam intensity,
    # roughness, kerbs; real scans: points to fix 23 -> 12 % KITTI, 29 -> 8 % RELLIS, BENCHMARKS.md),
    # regions.* from salt_ground.ground_regions.GroundRegionConfig; cmeans: the paper's fuzzy c-means on
    # 5x5 intensity histograms (clusters, window_cells, bins: salt_ground.ground_cluster.GroundClusterConfig)
    end_timeout_s: 60.0
superframe:
  ros__parameters:
    # defaults, descriptions and bounds: salt_aggregation.superframe.SuperframeConfig (window_frames = sn 7,
    # voxel_size_m, keyframe_translation_m, keyframe_rotation_deg)
    end_timeout_s: 60.0
pseudo_camera:
  ros__parameters:
    # defaults, descriptions and bounds: salt_alignment.pseudo_camera.PseudoCameraConfig (view: pseudo |
    # bev | origin; pseudo-images 480 x 360: SAM2 wants image_width_px: 640, image_height_px: 480 or more;
    # threads: N for a machine with cores to spare); set here only what differs
    end_timeout_s: 120.0
segmentation:
  ros__parameters:
    # defaults, descriptions and bounds: salt_segmentation.pipeline.PipelineConfig (nested groups prompts,
    # fusion, watershed, sam2, written as maps: fusion: {use_4d_nms: false}); set here only what differs.
    # backend: sam2 needs sam2: {checkpoint: X.pt}; threads: 2 on a machine with cores to spare (the
    # watershed images of the cameras on 2 threads, same masks: node wall time 141 -> 128 ms/frame here)
    end_timeout_s: 300.0
writer:
  ros__parameters:
    labels_topic: /salt/labels
    write_mcap: true
    write_kitti: true
    end_timeout_s: 300.0
