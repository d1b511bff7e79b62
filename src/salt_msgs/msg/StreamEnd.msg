# End of stream: the sender has sent everything. Topics are not ordered against each
# other, so a receiver flushes once it has seen frames_sent frames of the stream.

std_msgs/Header header                 # stamp = time the stream ended
string sender                          # node that ended the stream
uint32 frames_sent                     # frames (or clouds, for the player) the sender published
string[] topics                        # per-topic counts: topic names ...
uint32[] counts                        # ... and messages sent on each
string reason                          # "end_of_bag", "end_of_stream", "shutdown", ...
float64 stage_ms_median                # median processing time per frame in the sender, ms (0 = not measured)
