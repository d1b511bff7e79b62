# Labels aligned 1:1 with the points of one source cloud.

std_msgs/Header header                 # stamp = source cloud stamp; frame_id = source cloud frame
uint32 frame_index                     # frame the source cloud belongs to
string source_topic                    # topic of the cloud these labels belong to
builtin_interfaces/Time source_stamp   # header stamp of that cloud
# How to read labels: "segment_id" (presegment id, 0 = unlabelled) or
# "semantic_kitti" (lower 16 bits semantic class, upper 16 bits instance id).
string encoding
uint32[] labels                        # one per point of the source cloud, in its point order (width * height)
