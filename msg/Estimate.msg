# A robot's full estimate after one filter step (fgddf_ros): mean and covariance of all
# its variables, so bags decode without guessing. Published twice per step: phase "local" on
# /<robot>/estimate_local as soon as the step's measurements are in (prediction + measurements, no
# fusion yet), phase "fused" on /<robot>/estimate when the step's fusion window closes.
std_msgs/Header header          # stamp = time of validity of the estimate (the step's time)
string robot
uint64 step                     # step on the team grid (valid at ~start_time + step dt)
string rule                     # fusion rule
string[] variables              # variable names, in array order
uint32[] dims                   # their dimensions
float64[] mean                  # length sum(dims)
float64[] covariance            # sum(dims) x sum(dims), row-major
float64 deflation               # conservative-filtering constant lambda of this step (1 = none)
string[] fused_senders          # fusion messages fused in this step, in order: senders ...
uint32[] fused_seqs             # ... and their seq numbers
float64[] fused_omegas          # ... and hs_ci's weight omega of each (NaN for other rules)
string[] measurement_sources    # measurements used in this step: Measurement.source ...
uint32[] measurement_seqs       # ... and Measurement.seq
string[] confirmed_recipients   # own fusion messages of this step whose ack was applied: recipients ...
uint32[] confirmed_seqs         # ... their seq numbers
bool[] confirmed_delivered      # ... and whether the ack said fused (counters; no filter depends on acks)
string[] sent_recipients        # own fusion messages sent in this step (none in a caught-up step): recipients ...
uint32[] sent_seqs              # ... and their seq numbers
float64 processed               # ROS time on the node's clock (~clock_offset included) at which the step was processed and its fusion messages sent (0: unknown, older bags)
string phase                    # "local": prediction and the step's measurements, before any fusion; "fused": after the fusion window (empty in older bags: fused)
string[] control_variables      # variables predicted with a control input in this step (runtime/controls.py) ...
uint32[] control_dims           # ... the dimension of each control ...
float64[] control_values        # ... the controls u in the dynamics' units, concatenated in that order ...
float64[] control_covariances   # ... their covariances (each dim x dim, row-major), concatenated ...
bool[] control_gaps             # ... and whether each was the gap fallback (no odometry in the step)
