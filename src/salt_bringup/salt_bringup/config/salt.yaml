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
    beams: 64
    sensor_height_m: 0.0
    indoor: false
    end_timeout_s: 60.0
ground_cluster:
  ros__parameters:
    # regions: graph segmentation that stops at class borders (per-beam intensity, roughness, kerbs;
    # real scans: points to fix 23 -> 12 % KITTI, 29 -> 8 % RELLIS, BENCHMARKS.md); cmeans: the paper's
    # fuzzy c-means on 5x5 intensity histograms (clusters, window_cells, bins)
    method: regions
    regions:
      min_region_points: 200
      small_region_max_weight: 0.5
      region_merge_threshold: 0.15
      step_scale_m: 0.1
    cell_size_m: 0.2
    clusters: 20
    window_cells: 5
    bins: 10
    end_timeout_s: 60.0
superframe:
  ros__parameters:
    window_frames: 7          # sn
    voxel_size_m: 0.2
    keyframe_translation_m: 10.0
    keyframe_rotation_deg: 45.0
    end_timeout_s: 60.0
pseudo_camera:
  ros__parameters:
    view: pseudo              # pseudo | bev | origin (ablations)
    optimise: true
    t_m: 6.0
    alpha_deg: 20.0
    ground_height_m: 0.0
    # pseudo-image size (the focal length scales with it: same field of view). 480 x 360 gives the
    # watershed backend the quality of 640 x 480 at ~0.6x the pixels (BENCHMARKS.md); SAM2 resizes to
    # its own input (1024): give it 640 x 480 or more
    image_width_px: 480
    image_height_px: 360
    image_cameras: [0]
    threads: 1                # cameras rendered on N threads: for a machine with cores to spare (on 2 busy
                              # cores 2 threads cost ~10 % more CPU here and gain nothing, BENCHMARKS.md)
    end_timeout_s: 120.0
segmentation:
  ros__parameters:
    backend: watershed        # watershed (weights-free) | sam2 (give sam2_checkpoint)
    segmenter_threads: 1      # watershed images of the cameras on N threads (same masks): 2 on a machine
                              # with cores to spare (the node's own wall time 141 -> 128 ms/frame here)
    fine_eps_m: 0.6
    fine_min_samples: 30
    coarse_eps_m: 1.2
    coarse_min_samples: 50
    use_3d_nms: true
    use_4d_nms: true
    psi_threshold: 0.7
    use_smoothing: true
    window_frames: 10
    end_timeout_s: 300.0
writer:
  ros__parameters:
    labels_topic: /salt/labels
    write_mcap: true
    write_kitti: true
    end_timeout_s: 300.0
