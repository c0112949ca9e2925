# Information over the common variables of one link, from sender to recipient (fgddf_ros).
# Published on /<sender>/fusion/to_<recipient>. Arrays are in the order of `variables`.
std_msgs/Header header          # stamp = time of validity (the filter step's time), not the send time
string sender                   # robot name of the sender (its namespace without the slash)
string recipient                # robot name of the recipient
uint32 seq                      # sender-side counter per link (rospy overwrites header.seq)
uint32 step                     # filter step the information is valid at (step 0 = ~start_time)
string rule                     # hs_cf: difference to the sender's channel filter; hs_ci, naive: marginal
string[] variables              # common variable names, in array order
uint32[] dims                   # their dimensions
float64[] information_vector    # zeta, length sum(dims)
float64[] information_matrix    # Lambda, sum(dims) x sum(dims), row-major
uint8[] auth                    # HMAC-SHA256 with the team key (empty without one; fgddf_ros.runtime.auth)
