# Masks of one pseudo-camera for one frame: one id image, each pixel the object id
# of the mask covering it.

std_msgs/Header header                 # stamp of the centre frame; frame_id = pseudo-camera frame name
uint32 frame_index                     # centre frame
uint32 camera_index                    # pseudo-camera the masks belong to
uint32 height                          # image rows, pixels
uint32 width                           # image columns, pixels
uint32[] object_ids                    # row-major height x width; 0 = no object
