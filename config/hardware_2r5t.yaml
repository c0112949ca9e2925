# fgddf_ros scenario: the paper's hardware experiment (Section IV-B).
# Two Jackal UGVs track five targets under Vicon motion capture. Each robot estimates
# three targets and its own constant measurement bias; target T3 is common.
# Units: metres, seconds, metres per second. Covariances accept a number (times I),
# a list (the diagonal) or a full matrix; each is checked symmetric positive definite.

scenario:
  name: hardware_2r5t        # free text, used in reports
  description: 2 robots, 5 nearly-constant-velocity targets, bias states, one shared target
  dt: 0.1                    # filter period [s]; the ROS nodes run on this period of ROS time
  steps: 200                 # run length [steps] for simulation and Monte Carlo (default 200)

# Named dynamics models, referenced by the variables below.
models:
  target_ncv:
    type: constant_velocity  # t = [x, xdot, y, ydot], F = [[1,dt,0,0],[0,1,0,0],[0,0,1,dt],[0,0,0,1]]
    Q: 0.08                  # full additive process noise per step (0.08 I4, reference code)
  bias:
    type: static             # constant, no process noise, no time index
    dim: 2

# Variables: kind (target | bias | pose | landmark | other), dynamics (a model above
# or an inline mapping), prior (mean, cov), optional truth (true value used to
# synthesize data; without it the truth is simulated, see `truth:`).
variables:
  T1: {kind: target, dynamics: target_ncv, prior: {mean: 0.0, cov: 100.0}}
  T2: {kind: target, dynamics: target_ncv, prior: {mean: 0.0, cov: 100.0}}
  T3: {kind: target, dynamics: target_ncv, prior: {mean: 0.0, cov: 100.0}}
  T4: {kind: target, dynamics: target_ncv, prior: {mean: 0.0, cov: 100.0}}
  T5: {kind: target, dynamics: target_ncv, prior: {mean: 0.0, cov: 100.0}}
  S1: {kind: bias, dynamics: bias, prior: {mean: [5.0, 5.0], cov: 10.0}, truth: [3.0, 4.0]}
  S2: {kind: bias, dynamics: bias, prior: {mean: [5.0, 5.0], cov: 10.0}, truth: [6.5, 3.0]}

# Robots: the variables each estimates (this order is the order of its state vector)
# and its sensors. Sensor types:
#   biased_position: y = [x_t + b_x, y_t + b_y] + v   (relative target position with bias)
#   bias:            m = s + v                        (landmark measurement of the bias)
#   range_bearing_landmarks / range_bearing_target:  [range, bearing] from a pose
# R is the measurement noise covariance; the paper uses R1 = diag(1, 10) for robot 1
# and R2 = diag(3, 3) for robot 2 on both measurement types.
robots:
  robot1:
    variables: [T1, T2, T3, S1]
    vicon_body: jackal1      # the robot's own motion-capture body: its bias measurements m = s + v (and the simulator's pose)
    sensors:
      - {type: biased_position, target: T1, bias: S1, R: [1.0, 10.0]}
      - {type: biased_position, target: T2, bias: S1, R: [1.0, 10.0]}
      - {type: biased_position, target: T3, bias: S1, R: [1.0, 10.0]}
      - {type: bias, bias: S1, R: [1.0, 10.0]}
  robot2:
    variables: [T3, T4, T5, S2]
    vicon_body: jackal2
    sensors:
      - {type: biased_position, target: T3, bias: S2, R: [3.0, 3.0]}
      - {type: biased_position, target: T4, bias: S2, R: [3.0, 3.0]}
      - {type: biased_position, target: T5, bias: S2, R: [3.0, 3.0]}
      - {type: bias, bias: S2, R: [3.0, 3.0]}

# Communication graph: undirected links between robots that share variables.
# hs_cf needs a tree (no loop); success_prob in [0, 1] is the probability that one
# fusion message is delivered (default 1.0).
network:
  links: [[robot1, robot2]]
  success_prob: 1.0

# Fusion: rule hs_cf | hs_ci | hs_ici | naive | isolated (default hs_cf); conservative
# filtering conditional (default) | uniform (the paper's deflation) | none;
# ci_criterion logdet (default) | trace for the omega of hs_ci and hs_ici.
# cf_fallback ici (default) | ci: how hs_cf fuses a link whose common part is unknown
# (a lost message, a restart): inverse covariance intersection or covariance intersection.
# cf_resend fusing_end (default) | both_ends | none: after an exchange that reached one end
# only, hs_cf's messages carry the sender's marginal after that step and the union rule fuses:
# at the end that fused, when the end that missed fused another link (fusing_end), or at both
# ends (more accurate under loss, more over-confident after long gaps; docs/conservative.md).
fusion:
  rule: hs_cf
  conservative: conditional
  ci_criterion: logdet

# Measurement update: the hardware scenario is linear, so one linearization is exact.
# max_iterations > 1 relinearizes nonlinear measurements at the updated mean (iterated
# EKF) while the mean moves more than tolerance (default 1 and 1e-3).
filter:
  max_iterations: 1
  tolerance: 0.001

# Truth simulation (Monte Carlo, demo, motion-capture simulator).
truth:
  # mocap_outliers: {radius: 1.5, prob: 1.0}  # mocap simulator: a target within radius [m] of a
  #   robot is published at the robot (marker confusion); the clean truth goes to /mocap_truth;
  #   also start/duration [s after step 0], bodies [target bodies] and topic_prefix (confused poses
  #   on that prefix only: one robot's fault, docs/ros.md "Motion-capture outliers")
  targets:
    motion: straight_then_turn   # drive straight, then turn right; repeat
    speed: 0.5                   # [m/s]
    straight_time: 4.0           # [s] straight segment
    turn_time: 0.5               # [s] right turn
    turn_angle_mean_deg: 90.0    # mean turn angle [deg]; wheel slip makes it random
    turn_angle_std_deg: 25.0     # [deg]
    area: 10.0                   # initial positions uniform in [-area/2, area/2]^2 [m]

# Motion capture (vrpn_client_ros topics /vrpn_client_node/<body>/pose). Every body the team uses is
# named here (targets) or in robots.<R>.vicon_body (the robots); a bag with other names:
# fgddf run-bag --bodies T1=NAME,robot1=NAME,... (README, "Running the robots on a recorded mocap bag").
vicon:
  topic_prefix: /vrpn_client_node
  frame_id: world
  bodies: {T1: target1, T2: target2, T3: target3, T4: target4, T5: target5}

# What a robot accepts from the network (all optional; these are the defaults). A violation is
# a counted rejection with its reason in /diagnostics, never a state change (docs/ros.md).
integrity:
  information_max: 1.0e+12   # largest |zeta_i|, |Lambda_ij| of a fusion message
  mean_max: 1.0e+5           # largest |mean| after fusing a message [m]
  r_min: 1.0e-10            # eigenvalue range of a measurement's R [m^2]
  r_max: 1.0e+10
  value_max: 1.0e+5          # largest |z| of a measurement or a motion-capture position [m]
  future_steps: 5           # fusion messages at most this many steps ahead are buffered
  stamp_future: 1.0         # measurements and poses stamped further ahead of the clock are rejected [s]
  max_pending: 10000        # measurements queued at most
  consistency: 0.999999     # track-to-track chi-square gate of fusion messages (0: off)
  nis: 0.999999             # NIS gate of each measurement in the fusion node (0: off)
  # bounded trust in teammates (docs/theory.md section 12):
  ceiling_margin: 1.5       # a message claiming more than this times the team's information ceiling: over_ceiling (0: off)
  ceiling_rate: 2.0         # measurements per sensor and step the ceiling allows for (Vicon ~sensor_min_period 0.5 dt)
  ceiling_min_range: 0.5    # smallest range of a range-bearing measurement the ceiling allows for [m]
  consistency_window: 10    # the last this many messages of a link tested together: inconsistent_window (0: off)
  trust_failures: 3         # this many over_ceiling/inconsistent/inconsistent_window rejections ...
  trust_window: 10          # ... within this many steps quarantine the neighbour ...
  quarantine_time: 5.0      # ... for this long [s]; it then rejoins by intersection
  lockin_window: 10         # lock-in: own measurements of a variable mostly gated in lockin_gated of the
  lockin_gated: 5           #   last lockin_window steps: re-initialise it from its prior (0: off)
  recovery_time: 2.0        # after that, no neighbour's message on it for this long [s]
