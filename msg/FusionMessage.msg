# Information over the common variables of one link, from sender to recipient (fgddf_ros).
# Published on /<sender>/fusion/to_<recipient>. Arrays are in the order of `variables`.
std_msgs/Header header          # stamp = time of validity (the filter step's time), not the send time
string sender                   # robot name of the sender (its namespace without the slash)
string recipient                # robot name of the recipient
uint32 seq                      # sender-side counter per link (rospy overwrites header.seq)
uint64 step                     # step on the team grid: valid at ~start_time + step dt (docs/ros.md)
string rule                     # fusion rule; the arrays are the sender's marginal over the common variables
uint32 incarnation              # random id of this run of the sender (a restarted robot picks a new one)
uint8 prev_mode                 # how the sender fused the recipient's previous-step message: 0 not, 1 prior, 2 cf, 3 ci
bool prev_clean                 # the sender fused no other link in the previous step
uint32 peer_incarnation         # the recipient's incarnation in that previous-step message (0: none fused)
string[] variables              # common variable names, in array order
uint32[] dims                   # their dimensions
float64[] information_vector    # zeta, length sum(dims)
float64[] information_matrix    # Lambda, sum(dims) x sum(dims), row-major
float64[] prev_after_information_vector  # the sender's marginal after its previous step's fusions (hs_cf
float64[] prev_after_information_matrix  #   on a link whose both ends fused another link; empty: none)
uint8[] auth                    # HMAC-SHA256 with the team key (empty without one; fgddf_ros.runtime.auth)
