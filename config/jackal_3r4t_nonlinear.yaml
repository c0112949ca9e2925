# fgddf_ros scenario: jackal_3r4t_nonlinear - three Jackal UGVs, nonlinear, under motion capture.
# A chain robot1 - robot2 - robot3; robot i estimates its own pose r_i = [x, y, theta] (local)
# and two targets, each shared with a neighbour (robot1: T1, T2; robot2: T2, T3; robot3: T3, T4).
# Every robot measures range and bearing to four known landmarks and to its targets; the Vicon node
# (fgddf_ros/ros/vicon_node.py) synthesises them from the motion-capture poses of the robot's own
# body (position and yaw) and of the target bodies (docs/ros.md, "Relative measurements").
# The schema is that of config/hardware_2r5t.yaml. Units: m, s, rad. Covariances: a number
# (times I), a list (diagonal) or a full matrix.

scenario:
  name: jackal_3r4t_nonlinear
  description: 3 Jackals (unicycle poses), 4 nearly-constant-velocity targets, range-bearing, chain
  dt: 0.1                   # filter period [s]
  steps: 300                # run length [steps]: 30 s

models:
  jackal:                   # skid-steer unicycle: x+ = x + v cos(th) dt, y+ = y + v sin(th) dt,
    type: unicycle          #                     th+ = th + omega dt; control [v, omega] (odometry's twist)
    Q: [0.0004, 0.0004, 0.0001]   # additive noise per step [m^2, m^2, rad^2]: 2 cm, 0.6 deg
  target_ncv:
    type: constant_velocity # t = [x, xdot, y, ydot], no control input
    Q: [0.001, 0.01, 0.001, 0.01]   # additive noise per step [m^2, m^2/s^2]: velocity 0.1 m/s per step covers
                            # the turns of truth.targets (0.4 m/s turned by ~90 deg in 0.5 s); straight
                            # segments make the target NEES ~2.2 of 4 (pessimistic), the poses' ~3 of 3

# Priors: robots start near their nominal positions (0.5 m, 0.1 rad standard deviation), which the
# simulated truth is drawn from; targets anywhere in the 10 m arena (position variance 10 m^2,
# velocity variance 1 m^2/s^2). The truth of the targets is simulated (truth.targets).
variables:
  r1: {kind: pose, dynamics: jackal, prior: {mean: [-2.0, -2.0, 0.785], cov: [0.25, 0.25, 0.01]}}
  r2: {kind: pose, dynamics: jackal, prior: {mean: [2.0, -2.0, 2.356], cov: [0.25, 0.25, 0.01]}}
  r3: {kind: pose, dynamics: jackal, prior: {mean: [0.0, 2.5, -1.571], cov: [0.25, 0.25, 0.01]}}
  T1: {kind: target, dynamics: target_ncv, prior: {mean: 0.0, cov: [10.0, 1.0, 10.0, 1.0]}}
  T2: {kind: target, dynamics: target_ncv, prior: {mean: 0.0, cov: [10.0, 1.0, 10.0, 1.0]}}
  T3: {kind: target, dynamics: target_ncv, prior: {mean: 0.0, cov: [10.0, 1.0, 10.0, 1.0]}}
  T4: {kind: target, dynamics: target_ncv, prior: {mean: 0.0, cov: [10.0, 1.0, 10.0, 1.0]}}

# Robots: sensors range_bearing_landmarks (known landmarks at the corners of a 12 m square around
# the arena; message field `landmark` = the index in this list) and range_bearing_target to each
# target. R = diag(range var [m^2], bearing var [rad^2]): 0.3 m and 2 deg standard deviation.
# max_range [m] (optional, range-bearing sensors): a point further than this is not measured
# (default unlimited); 15 m sees the whole arena. min_range [m] (optional, default 0): a blind zone;
# a target is never nearer to a Jackal than its size, and at a few cm the bearing is meaningless.
robots:
  robot1:
    variables: [r1, T1, T2]
    vicon_body: jackal1     # its own motion-capture body: its pose (position and yaw) for every range-bearing
    sensors:
      - {type: range_bearing_landmarks, pose: r1, R: [0.09, 0.0012], landmarks: [[-6.0, -6.0], [6.0, -6.0], [6.0, 6.0], [-6.0, 6.0]]}
      - {type: range_bearing_target, pose: r1, target: T1, R: [0.09, 0.0012], max_range: 15.0, min_range: 0.5}
      - {type: range_bearing_target, pose: r1, target: T2, R: [0.09, 0.0012], max_range: 15.0, min_range: 0.5}
  robot2:
    variables: [r2, T2, T3]
    vicon_body: jackal2
    sensors:
      - {type: range_bearing_landmarks, pose: r2, R: [0.09, 0.0012], landmarks: [[-6.0, -6.0], [6.0, -6.0], [6.0, 6.0], [-6.0, 6.0]]}
      - {type: range_bearing_target, pose: r2, target: T2, R: [0.09, 0.0012], max_range: 15.0, min_range: 0.5}
      - {type: range_bearing_target, pose: r2, target: T3, R: [0.09, 0.0012], max_range: 15.0, min_range: 0.5}
  robot3:
    variables: [r3, T3, T4]
    vicon_body: jackal3
    sensors:
      - {type: range_bearing_landmarks, pose: r3, R: [0.09, 0.0012], landmarks: [[-6.0, -6.0], [6.0, -6.0], [6.0, 6.0], [-6.0, 6.0]]}
      - {type: range_bearing_target, pose: r3, target: T3, R: [0.09, 0.0012], max_range: 15.0, min_range: 0.5}
      - {type: range_bearing_target, pose: r3, target: T4, R: [0.09, 0.0012], max_range: 15.0, min_range: 0.5}

# Chain links; hs_cf needs a tree. success_prob: probability one message is delivered.
network:
  links: [[robot1, robot2], [robot2, robot3]]
  success_prob: 1.0

# rule hs_cf | hs_ci | hs_ici | naive | isolated; conservative conditional | uniform | none.
fusion:
  rule: hs_cf
  conservative: conditional
  ci_criterion: logdet

# Nonlinear measurement update: relinearize at the updated mean (iterated EKF) up to
# max_iterations times while the mean moves more than tolerance [m or rad] (as sim_5r6t):
# the first range-bearing of a target seen from a wide prior is far from linear.
filter:
  max_iterations: 5
  tolerance: 0.01

# Truth simulation (Monte Carlo, demo, motion-capture simulator).
truth:
  targets:
    motion: straight_then_turn   # drive straight, then turn right; repeat (as hardware_2r5t)
    speed: 0.4                   # [m/s]
    straight_time: 4.0           # [s] straight segment
    turn_time: 0.5               # [s] right turn
    turn_angle_mean_deg: 90.0    # mean turn angle [deg]; wheel slip makes it random
    turn_angle_std_deg: 25.0     # [deg]
    area: 10.0                   # initial positions uniform in [-area/2, area/2]^2 [m]
  # robots: forward speed [m/s] and yaw rate turn_rate_amplitude sin(2 pi t / steer_period + random phase) [rad/s]
  robots: {speed: 0.3, turn_rate_amplitude: 0.3, steer_period: 20.0}

# Motion capture (vrpn_client_ros topics /vrpn_client_node/<body>/pose): target bodies here, the
# robots' in robots.<R>.vicon_body.
vicon:
  topic_prefix: /vrpn_client_node
  frame_id: world
  bodies: {T1: target1, T2: target2, T3: target3, T4: target4}
