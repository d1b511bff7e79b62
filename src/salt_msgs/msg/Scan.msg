# One merged multi-LiDAR frame in the base frame, with its estimated pose.
# Produced by salt_aggregation's odometry node; every later stage joins back to
# the raw clouds through frame_index and the per-point (lidar_id, point_index).

# Values of the uint8 point field `ground` that salt_ground's ground split appends to `cloud`.
uint8 POINT_OBJECT=0                   # an object point (segmented from the pseudo-images)
uint8 POINT_GROUND=1                   # a ground point (clustered into ground regions)
uint8 POINT_CEILING=2                  # a ceiling point (indoor mode only)

std_msgs/Header header                 # stamp = stamp of the primary LiDAR cloud; frame_id = base frame (e.g. base_link)
uint32 frame_index                     # 0-based index of this frame in the stream, assigned by the odometry node

# Merged cloud in the base frame. Fields: x, y, z (float32, metres, base frame),
# intensity (float32, normalised per LiDAR to [0, 1]), lidar_id (uint8, index into
# source_topics), point_index (uint32, index of the point in its raw cloud),
# ring (uint16, laser index, 0 where the sensor has none), time (float32, seconds
# relative to header.stamp). Points with non-finite coordinates are left out.
sensor_msgs/PointCloud2 cloud

string[] source_topics                 # topic of each LiDAR merged here (lidar_id indexes this list)
builtin_interfaces/Time[] source_stamps # header stamp of each raw cloud, same order as source_topics
uint32[] source_point_counts           # width * height of each raw cloud, same order as source_topics
sensor_msgs/PointCloud2[] raw_clouds   # the raw clouds untouched (sensor frames), same order as source_topics

geometry_msgs/Pose pose                # pose of the base frame in the odometry frame (metres, unit quaternion)
string odom_frame_id                   # name of the odometry (world) frame, e.g. odom
bool pose_valid                        # false when odometry could not estimate a pose for this frame
string[] warnings                      # problems found in this frame's input (topic, field, reason), empty when clean
SkippedFrame[] skipped_before         # frames dropped since the previous Scan (e.g. by the overload policy)
