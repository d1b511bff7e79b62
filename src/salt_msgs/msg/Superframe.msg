# Object points of frames [frame_index - half_window, frame_index + half_window]
# moved into the base frame of frame_index and voxelised.

uint32 NO_VOXEL=4294967295             # point_voxel of a point in no voxel (0xFFFFFFFF: a ground point)

std_msgs/Header header                 # stamp and base frame of the centre frame
uint32 frame_index                     # centre frame
bool is_keyframe                       # true when the centre frame is a keyframe
uint32 keyframe_index                  # index of the keyframe this frame belongs to (the latest keyframe at or before it)
uint32[] member_frames                 # frame indices accumulated here
float32 voxel_size_m                   # voxel edge length, metres

# Voxels in the centre frame: fields x, y, z (float32, metres, voxel centre in the
# base frame of the centre frame), intensity (float32, max normalised intensity in
# the voxel), count (uint32, number of points in the voxel).
sensor_msgs/PointCloud2 voxels

# Mapping from the centre frame's own object points to voxels: for point k of the
# centre frame's merged Scan cloud (in cloud order), point_voxel[k] is its voxel
# index, or NO_VOXEL for ground points (not in this superframe).
uint32[] point_voxel

geometry_msgs/Pose pose                # pose of the centre frame in the odometry frame
