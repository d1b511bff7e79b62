# A superframe rendered from one pseudo-camera.

std_msgs/Header header                 # stamp of the centre frame; frame_id = pseudo-camera frame name
uint32 frame_index                     # centre frame of the rendered superframe
uint32 camera_index                    # 0 = primary pseudo-camera
uint32 camera_count                    # pseudo-images rendered for this frame (camera_index < camera_count): the segmentation waits for all of them
sensor_msgs/Image rgb                  # pseudo-colour image, encoding rgb8
# Per-pixel voxel index into the superframe's voxel list, row-major height x width,
# Superframe.NO_VOXEL (0xFFFFFFFF) where no voxel is visible.
uint32[] voxel_index
float32[] depth_m                      # per-pixel depth along the optical axis, metres, 0 where empty
float64[9] k                           # intrinsics, row-major 3x3 (pixels)
geometry_msgs/Pose camera_pose         # pose of the camera (optical frame: z forward, x right, y down) in the centre frame's base frame
