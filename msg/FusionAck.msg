# The recipient's answer to one FusionMessage: was it fused? (fgddf_ros)
# Published on /<recipient>/fusion/ack_to_<sender>. Acks feed the senders' counters and
# the recorded delivery; the filters do not depend on them (docs/conservative.md).
std_msgs/Header header          # stamp = time the decision was taken
string sender                   # robot that received the fusion message (sends this ack)
string recipient                # robot that sent the fusion message
uint64 step                     # step of the acknowledged message
uint32 seq                      # seq of the acknowledged message
bool fused                      # true: fused into the sender of this ack
string reason                   # if not fused: dropped, stale, late, future_overflow, or a rejection reason
uint8[] auth                    # HMAC-SHA256 with the team key (empty without one; fgddf_ros.runtime.auth)
