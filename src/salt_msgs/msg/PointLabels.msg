# Labels aligned 1:1 with the points of one source cloud.

# The segment id space (encoding "segment_id"), one for ground and objects so they never collide:
uint32 UNLABELLED=0                    # no segment (only before every point is labelled)
uint32 CEILING_ID=998                  # the ceiling (indoor), one stuff segment
uint32 UNCLUSTERED_GROUND_ID=999       # ground points no ground region covers (fallback)
uint32 OBJECT_ID_BASE=1000             # ids below are ground (regions 1..CEILING_ID-1), ids from here objects
uint32 UNSEGMENTED_OBJECT_ID=1000      # object points no segment covers (fallback)
uint32 FIRST_OBJECT_ID=1001            # the first id of a real object segment
uint32 FIRST_CAMERA_OBJECT_ID=2147483648  # the first id the camera mode makes (salt_camera); the LiDAR path's stay below
uint32 MAX_SEGMENT_ID=4294967294       # the largest id (0xFFFFFFFF stays free as a sentinel)

std_msgs/Header header                 # stamp = source cloud stamp; frame_id = source cloud frame
uint32 frame_index                     # frame the source cloud belongs to
string source_topic                    # topic of the cloud these labels belong to
builtin_interfaces/Time source_stamp   # header stamp of that cloud
# How to read labels: "segment_id" (presegment id, 0 = unlabelled) or
# "semantic_kitti" (lower 16 bits semantic class, upper 16 bits instance id).
string encoding
uint32[] labels                        # one per point of the source cloud, in its point order (width * height)
