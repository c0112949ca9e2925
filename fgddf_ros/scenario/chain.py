"""Chain-network scenarios of the paper's simulation study (Section IV-A, Table II).

:func:`chain_scenario` builds the scenario mapping (the same schema as the YAML files)
for a chain of robots ``1 - 2 - ... - n``: Dubins/bicycle robots (wheelbase 0.6 m)
that localize with range and bearing to known landmarks and track their targets
(2-D positions with a known control input) with range and bearing. ``write_yaml``
renders it as a commented template; ``config/sim_5r6t.yaml`` and
``config/sim_10r12t.yaml`` were written by ``python -m fgddf_ros.scenario.chain``.
"""
import os
import sys
from dataclasses import asdict

import numpy as np

from .spec import FusionSettings, NetworkSettings, RobotMotion, TargetMotion

#: the paper's Table II: targets of robots 1..10
TABLE_II = [[1, 2], [2, 3], [3, 4, 5], [4, 5], [5, 6], [6, 7, 8], [7, 8, 9], [9, 10], [10, 11], [11, 12]]

DEFAULTS = {
    "dt": 0.1, "steps": 200, "wheelbase": 0.6,
    "robot_Q": [0.01, 0.01, 0.001],          # additive pose noise per step [m^2, m^2, rad^2]
    "target_Q": [0.01, 0.01],                # additive target noise per step [m^2]
    "robot_prior_var": [25.0, 25.0, 0.05],   # start perturbation: 25 m^2, heading 0.05 rad^2
    "target_prior_var": 20.0,                # targets sampled with variance 20 m^2
    "R_landmark": [0.09, 0.0012],            # range 0.3 m, bearing 2 deg (std)
    "R_target": [0.09, 0.0012],
    "start_square": 20.0,                    # robots start uniformly in a 20 m x 20 m square
    "landmark_square": 200.0,                # landmarks in a 200 m x 200 m square
    "landmarks_per_robot": 4,
    "max_iterations": 5, "tolerance": 0.3,   # iterated EKF for range and bearing (scenario filter:)
}


def chain_assignment(n_robots):
    """Targets of each robot: Table II for up to 10 robots; beyond, robot i holds T_i, T_{i+1}."""
    if n_robots <= len(TABLE_II):
        out = [list(t) for t in TABLE_II[:n_robots]]
        n_t = max(max(t) for t in out)
        if n_robots == 5:
            n_t = 6
        return out, n_t
    return [[i, i + 1] for i in range(1, n_robots + 1)], n_robots + 1


def chain_scenario(n_robots, seed=2024, name=None, **overrides):
    """The scenario mapping of a chain of ``n_robots`` (nominal positions drawn with ``seed``)."""
    p = dict(DEFAULTS)
    p.update(overrides)
    rng = np.random.default_rng(seed)
    assign, n_t = chain_assignment(n_robots)
    half = p["start_square"] / 2.0
    lhalf = p["landmark_square"] / 2.0
    landmarks = [[round(float(x), 2) for x in rng.uniform(-lhalf, lhalf, 2)] for _ in range(8)]
    variables, robots = {}, {}
    for i in range(1, n_robots + 1):
        xy = rng.uniform(-half, half, 2)
        variables["r%d" % i] = {"kind": "pose", "dynamics": "robot",
                                "prior": {"mean": [round(float(xy[0]), 2), round(float(xy[1]), 2),
                                                   round(float(rng.uniform(-np.pi, np.pi)), 3)],
                                          "cov": list(p["robot_prior_var"])}}
    for m in range(1, n_t + 1):
        xy = rng.uniform(-half, half, 2)
        variables["T%d" % m] = {"kind": "target", "dynamics": "target",
                                "prior": {"mean": [round(float(xy[0]), 2), round(float(xy[1]), 2)],
                                          "cov": p["target_prior_var"]}}
    for i, targets in enumerate(assign, start=1):
        start = np.array(variables["r%d" % i]["prior"]["mean"][:2])
        near = sorted(landmarks, key=lambda l: np.hypot(l[0] - start[0], l[1] - start[1]))
        sensors = [{"type": "range_bearing_landmarks", "pose": "r%d" % i, "R": list(p["R_landmark"]),
                    "landmarks": near[:p["landmarks_per_robot"]]}]
        sensors += [{"type": "range_bearing_target", "pose": "r%d" % i, "target": "T%d" % t,
                     "R": list(p["R_target"])} for t in targets]
        robots["robot%d" % i] = {"variables": ["r%d" % i] + ["T%d" % t for t in targets],
                                 "vicon_body": "jackal%d" % i, "sensors": sensors}
    return {
        "scenario": {"name": name or "chain_%dr%dt" % (n_robots, n_t), "dt": p["dt"], "steps": p["steps"],
                     "description": "%d-robot chain, %d targets (paper Section IV-A)" % (n_robots, n_t)},
        "models": {"robot": {"type": "bicycle", "wheelbase": p["wheelbase"], "Q": list(p["robot_Q"])},
                   "target": {"type": "controlled_position", "Q": list(p["target_Q"])}},
        "variables": variables,
        "robots": robots,
        "network": {"links": [["robot%d" % i, "robot%d" % (i + 1)] for i in range(1, n_robots)],
                    "success_prob": NetworkSettings.success_prob},
        "fusion": asdict(FusionSettings()),
        "filter": {"max_iterations": p["max_iterations"], "tolerance": p["tolerance"]},
        "truth": {"targets": {k: getattr(TargetMotion, k) for k in ("motion", "speed", "turn_rate_std")},
                  "robots": asdict(RobotMotion())},
    }


def _flow(x):
    if isinstance(x, (list, tuple)):
        return "[" + ", ".join(_flow(v) for v in x) + "]"
    if isinstance(x, dict):
        return "{" + ", ".join("%s: %s" % (k, _flow(v)) for k, v in x.items()) + "}"
    return repr(x) if isinstance(x, float) else str(x)


def write_yaml(d, path):
    """Write a chain scenario as a commented template."""
    s, m = d["scenario"], d["models"]
    L = ["# fgddf_ros scenario: %s - the paper's nonlinear simulation study (Section IV-A)." % s["name"],
         "# A chain network robot1 - robot2 - ...; robot i estimates its pose r_i = [x, y, theta]",
         "# (local) and the targets of Table II (2-D positions, shared with neighbours).",
         "# Written by `python -m fgddf_ros.scenario.chain`; the schema is that of config/hardware_2r5t.yaml.",
         "# Units: m, s, rad. Covariances: a number (times I), a list (diagonal) or a full matrix.",
         "", "scenario:",
         "  name: %s" % s["name"],
         "  description: %s" % s["description"],
         "  dt: %s                   # filter period [s]" % s["dt"],
         "  steps: %d                # run length [steps]" % s["steps"],
         "", "models:",
         "  robot:                    # Dubins/bicycle: x+ = x + v cos(th) dt, y+ = y + v sin(th) dt,",
         "    type: bicycle           #                 th+ = th + v/L tan(phi) dt; control [v, phi] known",
         "    wheelbase: %s          # L [m]" % m["robot"]["wheelbase"],
         "    Q: %s   # additive noise per step [m^2, m^2, rad^2]" % _flow(m["robot"]["Q"]),
         "  target:                   # x+ = x + u + w with a known control displacement u",
         "    type: controlled_position",
         "    Q: %s         # additive noise per step [m^2]" % _flow(m["target"]["Q"]),
         "",
         "# Priors: robots start at a nominal position (uniform in a 20 m square) perturbed with",
         "# variance 25 m^2; targets with variance 20 m^2. The simulated truth is drawn from the prior.",
         "variables:"]
    for k, v in d["variables"].items():
        L.append("  %s: %s" % (k, _flow(v)))
    L += ["", "# Sensors: range_bearing_landmarks (known landmarks in a 200 m square, the 4 nearest to the",
          "# robot's start) and range_bearing_target to each of its targets; R = diag(range var [m^2],",
          "# bearing var [rad^2]), here 0.3 m and 2 deg standard deviation. Optional max_range [m] on",
          "# either: a point further than this is not measured (default unlimited, as here).", "robots:"]
    for k, r in d["robots"].items():
        L.append("  %s:" % k)
        L.append("    variables: %s" % _flow(r["variables"]))
        L.append("    vicon_body: %s%s" % (r["vicon_body"], "         # its motion-capture body (over ROS: its pose for "
                                                     "the range-bearing measurements)" if k == "robot1" else ""))
        L.append("    sensors:")
        for sdef in r["sensors"]:
            L.append("      - %s" % _flow(sdef))
    L += ["", "# Chain links; hs_cf needs a tree. success_prob: probability one message is delivered.",
          "network:", "  links: %s" % _flow(d["network"]["links"]),
          "  success_prob: %s" % d["network"]["success_prob"],
          "", "# rule hs_cf | hs_ci | hs_ici | naive | isolated; conservative conditional | uniform | none.",
          "fusion:", "  rule: %s" % d["fusion"]["rule"], "  conservative: %s" % d["fusion"]["conservative"],
          "  ci_criterion: %s" % d["fusion"]["ci_criterion"],
          "", "# Nonlinear measurement update: relinearize at the updated mean (iterated EKF) up to",
          "# max_iterations times while the mean moves more than tolerance [m or rad] (default 1, 1e-3).",
          "# The wide priors (25 m^2) make a single linearization over-confident in the first steps.",
          "filter:", "  max_iterations: %d" % d["filter"]["max_iterations"],
          "  tolerance: %s" % d["filter"]["tolerance"],
          "", "# Truth simulation: target control u = speed dt [cos psi, sin psi], psi a random walk",
          "# (turn_rate_std rad per step); robots drive at `speed` with steering",
          "# steer_amplitude sin(2 pi t / steer_period + random phase).",
          "truth:",
          "  targets: %s" % _flow(d["truth"]["targets"]),
          "  robots: %s" % _flow(d["truth"]["robots"]), ""]
    with open(path, "w") as f:
        f.write("\n".join(L))


def main(argv=None):
    out = (argv or sys.argv[1:] or ["config"])[0]
    for n, name in ((5, "sim_5r6t"), (10, "sim_10r12t")):
        write_yaml(chain_scenario(n, name=name), os.path.join(out, name + ".yaml"))
        print("wrote", os.path.join(out, name + ".yaml"))


if __name__ == "__main__":
    main()
