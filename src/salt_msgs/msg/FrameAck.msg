# Sent by the writer once the labels of a frame are on disk; the player in lockstep
# mode keeps at most a window of unacknowledged frames in flight.

std_msgs/Header header                 # stamp = stamp of the acknowledged frame
uint32 frame_index                     # acknowledged frame
uint32 frames_done                     # frames written so far
string[] source_topics                 # raw clouds of that frame ...
builtin_interfaces/Time[] source_stamps # ... and their stamps
