# fgddf_ros scenario: sim_5r6t - the paper's nonlinear simulation study (Section IV-A).
# A chain network robot1 - robot2 - ...; robot i estimates its pose r_i = [x, y, theta]
# (local) and the targets of Table II (2-D positions, shared with neighbours).
# Written by `python -m fgddf_ros.scenario.chain`; the schema is that of config/hardware_2r5t.yaml.
# Units: m, s, rad. Covariances: a number (times I), a list (diagonal) or a full matrix.

scenario:
  name: sim_5r6t
  description: 5-robot chain, 6 targets (paper Section IV-A)
  dt: 0.1                   # filter period [s]
  steps: 200                # run length [steps]

models:
  robot:                    # Dubins/bicycle: x+ = x + v cos(th) dt, y+ = y + v sin(th) dt,
    type: bicycle           #                 th+ = th + v/L tan(phi) dt; control [v, phi] known
    wheelbase: 0.6          # L [m]
    Q: [0.01, 0.01, 0.001]   # additive noise per step [m^2, m^2, rad^2]
  target:                   # x+ = x + u + w with a known control displacement u
    type: controlled_position
    Q: [0.01, 0.01]         # additive noise per step [m^2]

# Priors: robots start at a nominal position (uniform in a 20 m square) perturbed with
# variance 25 m^2; targets with variance 20 m^2. The simulated truth is drawn from the prior.
variables:
  r1: {kind: pose, dynamics: robot, prior: {mean: [9.51, 5.99, 0.608], cov: [25.0, 25.0, 0.05]}}
  r2: {kind: pose, dynamics: robot, prior: {mean: [-3.49, -5.87, -0.36], cov: [25.0, 25.0, 0.05]}}
  r3: {kind: pose, dynamics: robot, prior: {mean: [-4.44, 7.5, -1.802], cov: [25.0, 25.0, 0.05]}}
  r4: {kind: pose, dynamics: robot, prior: {mean: [-4.52, 6.14, -1.455], cov: [25.0, 25.0, 0.05]}}
  r5: {kind: pose, dynamics: robot, prior: {mean: [-4.64, -8.58, -0.206], cov: [25.0, 25.0, 0.05]}}
  T1: {kind: target, dynamics: target, prior: {mean: [-4.72, 7.78], cov: 20.0}}
  T2: {kind: target, dynamics: target, prior: {mean: [-4.27, 5.48], cov: 20.0}}
  T3: {kind: target, dynamics: target, prior: {mean: [-0.26, -0.64], cov: 20.0}}
  T4: {kind: target, dynamics: target, prior: {mean: [9.3, 7.96], cov: 20.0}}
  T5: {kind: target, dynamics: target, prior: {mean: [-8.42, -5.1], cov: 20.0}}
  T6: {kind: target, dynamics: target, prior: {mean: [-6.3, 8.11], cov: 20.0}}

# Sensors: range_bearing_landmarks (known landmarks in a 200 m square, the 4 nearest to the
# robot's start) and range_bearing_target to each of its targets; R = diag(range var [m^2],
# bearing var [rad^2]), here 0.3 m and 2 deg standard deviation. Optional max_range [m] on
# either: a point further than this is not measured (default unlimited, as here).
robots:
  robot1:
    variables: [r1, T1, T2]
    vicon_body: jackal1         # its motion-capture body (over ROS: its pose for the range-bearing measurements)
    sensors:
      - {type: range_bearing_landmarks, pose: r1, R: [0.09, 0.0012], landmarks: [[17.75, 23.36], [35.17, -57.14], [-38.11, 59.89], [-28.07, -66.08]]}
      - {type: range_bearing_target, pose: r1, target: T1, R: [0.09, 0.0012]}
      - {type: range_bearing_target, pose: r1, target: T2, R: [0.09, 0.0012]}
  robot2:
    variables: [r2, T2, T3]
    vicon_body: jackal2
    sensors:
      - {type: range_bearing_landmarks, pose: r2, R: [0.09, 0.0012], landmarks: [[17.75, 23.36], [35.17, -57.14], [-28.07, -66.08], [-38.11, 59.89]]}
      - {type: range_bearing_target, pose: r2, target: T2, R: [0.09, 0.0012]}
      - {type: range_bearing_target, pose: r2, target: T3, R: [0.09, 0.0012]}
  robot3:
    variables: [r3, T3, T4, T5]
    vicon_body: jackal3
    sensors:
      - {type: range_bearing_landmarks, pose: r3, R: [0.09, 0.0012], landmarks: [[17.75, 23.36], [-38.11, 59.89], [-78.92, 13.15], [35.17, -57.14]]}
      - {type: range_bearing_target, pose: r3, target: T3, R: [0.09, 0.0012]}
      - {type: range_bearing_target, pose: r3, target: T4, R: [0.09, 0.0012]}
      - {type: range_bearing_target, pose: r3, target: T5, R: [0.09, 0.0012]}
  robot4:
    variables: [r4, T4, T5]
    vicon_body: jackal4
    sensors:
      - {type: range_bearing_landmarks, pose: r4, R: [0.09, 0.0012], landmarks: [[17.75, 23.36], [-38.11, 59.89], [35.17, -57.14], [-78.92, 13.15]]}
      - {type: range_bearing_target, pose: r4, target: T4, R: [0.09, 0.0012]}
      - {type: range_bearing_target, pose: r4, target: T5, R: [0.09, 0.0012]}
  robot5:
    variables: [r5, T5, T6]
    vicon_body: jackal5
    sensors:
      - {type: range_bearing_landmarks, pose: r5, R: [0.09, 0.0012], landmarks: [[17.75, 23.36], [-28.07, -66.08], [35.17, -57.14], [-38.11, 59.89]]}
      - {type: range_bearing_target, pose: r5, target: T5, R: [0.09, 0.0012]}
      - {type: range_bearing_target, pose: r5, target: T6, R: [0.09, 0.0012]}

# Chain links; hs_cf needs a tree. success_prob: probability one message is delivered.
network:
  links: [[robot1, robot2], [robot2, robot3], [robot3, robot4], [robot4, robot5]]
  success_prob: 1.0

# rule hs_cf | hs_ci | hs_ici | naive | isolated; conservative conditional | uniform | none.
fusion:
  rule: hs_cf
  conservative: conditional
  ci_criterion: logdet

# Nonlinear measurement update: relinearize at the updated mean (iterated EKF) up to
# max_iterations times while the mean moves more than tolerance [m or rad] (default 1, 1e-3).
# The wide priors (25 m^2) make a single linearization over-confident in the first steps.
filter:
  max_iterations: 5
  tolerance: 0.3

# Truth simulation: target control u = speed dt [cos psi, sin psi], psi a random walk
# (turn_rate_std rad per step); robots drive at `speed` with steering
# steer_amplitude sin(2 pi t / steer_period + random phase).
truth:
  targets: {motion: model, speed: 0.5, turn_rate_std: 0.05}
  robots: {speed: 1.0, steer_amplitude: 0.1, steer_period: 20.0}
