# End of stream: the sender has sent everything. Topics are not ordered against each
# other, so a receiver flushes once it has seen frames_sent frames of the stream.

# Keys of `topics` that count something other than messages of a topic (a receiver reads only its
# input topic's count, so they do not disturb it):
string DROPPED_FRAMES="dropped_frames" # frames the sender dropped (its overload policy); listed as SkippedFrame
string FAILED_FRAMES="failed_frames"   # frames whose processing failed (fallback output sent)
string LOST_PREFIX="lost:"             # "lost:<topic>": messages announced on <topic> that never arrived

std_msgs/Header header                 # stamp = time the stream ended
string sender                          # node that ended the stream
uint32 frames_sent                     # frames (or clouds, for the player) the sender published
string[] topics                        # per-topic counts: topic names ...
uint32[] counts                        # ... and messages sent on each
string reason                          # "end_of_bag", "end_of_stream", "shutdown", ...
float64 stage_ms_median                # median processing time per frame in the sender, ms (0 = not measured)
