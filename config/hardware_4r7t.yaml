# fgddf_ros scenario: four Jackals on a chain, seven targets, Vicon motion capture.
# The paper's hardware experiment (config/hardware_2r5t.yaml) extended to a tree of four
# robots: robot1 - robot2 - robot3 - robot4, one shared target per link (T2, T4, T6), a
# constant measurement bias per robot. Same models and noise levels as the two-robot run.
# Units: metres, seconds, metres per second. Covariances accept a number (times I),
# a list (the diagonal) or a full matrix; each is checked symmetric positive definite.

scenario:
  name: hardware_4r7t        # free text, used in reports
  description: 4 robots on a chain, 7 nearly-constant-velocity targets, a bias per robot, one shared target per link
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

# Variables: targets T1..T7 (2-D nearly constant velocity), biases S1..S4 (one per robot,
# with the true value used to synthesize data).
variables:
  T1: {kind: target, dynamics: target_ncv, prior: {mean: 0.0, cov: 100.0}}
  T2: {kind: target, dynamics: target_ncv, prior: {mean: 0.0, cov: 100.0}}
  T3: {kind: target, dynamics: target_ncv, prior: {mean: 0.0, cov: 100.0}}
  T4: {kind: target, dynamics: target_ncv, prior: {mean: 0.0, cov: 100.0}}
  T5: {kind: target, dynamics: target_ncv, prior: {mean: 0.0, cov: 100.0}}
  T6: {kind: target, dynamics: target_ncv, prior: {mean: 0.0, cov: 100.0}}
  T7: {kind: target, dynamics: target_ncv, prior: {mean: 0.0, cov: 100.0}}
  S1: {kind: bias, dynamics: bias, prior: {mean: [5.0, 5.0], cov: 10.0}, truth: [3.0, 4.0]}
  S2: {kind: bias, dynamics: bias, prior: {mean: [5.0, 5.0], cov: 10.0}, truth: [6.5, 3.0]}
  S3: {kind: bias, dynamics: bias, prior: {mean: [5.0, 5.0], cov: 10.0}, truth: [4.0, 6.0]}
  S4: {kind: bias, dynamics: bias, prior: {mean: [5.0, 5.0], cov: 10.0}, truth: [5.5, 5.0]}

# Robots: each sees its targets through its own bias (R differs per robot: robot1 and robot2
# as in the paper's hardware run, robot3 and robot4 with other noise levels).
robots:
  robot1:
    variables: [T1, T2, S1]
    vicon_body: jackal1
    sensors:
      - {type: biased_position, target: T1, bias: S1, R: [1.0, 10.0]}
      - {type: biased_position, target: T2, bias: S1, R: [1.0, 10.0]}
      - {type: bias, bias: S1, R: [1.0, 10.0]}
  robot2:
    variables: [T2, T3, T4, S2]
    vicon_body: jackal2
    sensors:
      - {type: biased_position, target: T2, bias: S2, R: [3.0, 3.0]}
      - {type: biased_position, target: T3, bias: S2, R: [3.0, 3.0]}
      - {type: biased_position, target: T4, bias: S2, R: [3.0, 3.0]}
      - {type: bias, bias: S2, R: [3.0, 3.0]}
  robot3:
    variables: [T4, T5, T6, S3]
    vicon_body: jackal3
    sensors:
      - {type: biased_position, target: T4, bias: S3, R: [10.0, 1.0]}
      - {type: biased_position, target: T5, bias: S3, R: [10.0, 1.0]}
      - {type: biased_position, target: T6, bias: S3, R: [10.0, 1.0]}
      - {type: bias, bias: S3, R: [10.0, 1.0]}
  robot4:
    variables: [T6, T7, S4]
    vicon_body: jackal4
    sensors:
      - {type: biased_position, target: T6, bias: S4, R: [2.0, 2.0]}
      - {type: biased_position, target: T7, bias: S4, R: [2.0, 2.0]}
      - {type: bias, bias: S4, R: [2.0, 2.0]}

# Communication graph: undirected links between robots that share variables.
# hs_cf needs a tree (no loop); success_prob in [0, 1] is the probability that one
# fusion message is delivered (default 1.0).
network:
  links: [[robot1, robot2], [robot2, robot3], [robot3, robot4]]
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
  #   robot is published at the robot (marker confusion); the clean truth goes to /mocap_truth
  targets:
    motion: straight_then_turn   # drive straight, then turn right; repeat
    speed: 0.5                   # [m/s]
    straight_time: 4.0           # [s] straight segment
    turn_time: 0.5               # [s] right turn
    turn_angle_mean_deg: 90.0    # mean turn angle [deg]; wheel slip makes it random
    turn_angle_std_deg: 25.0     # [deg]
    area: 10.0                   # initial positions uniform in [-area/2, area/2]^2 [m]

# Motion capture (vrpn_client_ros topics /vrpn_client_node/<body>/pose).
vicon:
  topic_prefix: /vrpn_client_node
  frame_id: world
  bodies: {T1: target1, T2: target2, T3: target3, T4: target4, T5: target5, T6: target6, T7: target7}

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
