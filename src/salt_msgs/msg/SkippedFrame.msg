# A frame the graph received but did not label, told by the stage that dropped it (the writer lists
# every one in run.json skipped_frames).

int64 stamp_ns                         # the frame's stamp (its primary LiDAR's cloud), ns
string[] topics                        # the LiDAR topics of its clouds
string stage                           # the stage that dropped it, e.g. "odometry"
string reason                          # why, e.g. the overload policy and its limit
