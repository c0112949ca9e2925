"""The nonlinear path over ROS (issue 27): ``fgddf experiment config/jackal_3r4t_nonlinear.yaml``, three
unicycle Jackals that localise themselves by range and bearing to landmarks and track shared targets,
predicting with their own odometry, for 20 s, while a foreign node publishes bad odometry to robot1.

Checked against what is independent of the code under test:

* every robot's recorded controls are the simulator's odometry (computed here from the seed by the
  pure simulator function) and the garbage never entered: each bad kind counted under its reason;
* every estimate and message replays (``fgddf replay``) to the tolerance;
* the product's centralized reference (``fgddf evaluate``) agrees with a covariance-form iterated EKF
  written in tests/oracles.py, fed the recorded measurements and controls;
* each robot is conservative against that reference and close to it in RMSE against the truth.
"""
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from fgddf_ros.analysis.bagio import read_bag
from fgddf_ros.analysis.centralized import centralized_on_bag, compare_to_centralized
from fgddf_ros.analysis.replay import check_replay
from fgddf_ros.analysis.truth import from_bag_data
from fgddf_ros.programs import experiment
from fgddf_ros.scenario.loader import load_scenario
from fgddf_ros.sim.odometry import simulated_odometry
from fgddf_ros.sim.recording import simulate

from conftest import CONFIG, require_ros
from oracles import OracleEKF

JACKAL = os.path.join(CONFIG, "jackal_3r4t_nonlinear.yaml")
HERE = os.path.dirname(os.path.abspath(__file__))
DURATION, SEED, N_EACH = 20.0, 4, 4
GARBAGE = ("non_finite", "out_of_bounds", "not_symmetric", "not_positive_semidefinite", "future_stamp")


@pytest.fixture(scope="module")
def jackal(tmp_path_factory):
    require_ros()
    out = str(tmp_path_factory.mktemp("jackal"))
    procs = []

    def garbage(env, start):   # a foreign node on the team's master, publishing to robot1's odometry
        log = open(os.path.join(out, "garbage.log"), "w")
        procs.append((subprocess.Popen([sys.executable, os.path.join(HERE, "garbage_odometry.py"), "/robot1/odom",
                                        "%.3f" % start, str(N_EACH)], env=env, stdout=log, stderr=subprocess.STDOUT),
                      log))

    bag = experiment.run(JACKAL, out, rule="hs_cf", duration=DURATION, seed=SEED, during=garbage)
    for p, log in procs:
        p.wait(timeout=30)
        log.close()
    with open(os.path.join(out, "garbage.log")) as f:
        print(f.read())
    sc = load_scenario(JACKAL)
    return sc, read_bag(bag)


def _diag(data, robot):
    return data.diagnostics["fgddf/%s" % robot]


def test_the_robots_predict_with_the_simulators_odometry_and_the_garbage_is_counted_not_used(jackal):
    sc, data = jackal
    start = data.settings["robot1"].start_time
    odo = simulated_odometry(sc, simulate(sc, SEED, steps=int(math.ceil(DURATION / sc.dt)) + 1))
    for ro in odo.robots:
        ests = data.estimates[ro.robot]
        compared = gaps = 0
        for e in ests:
            if e.step == data.settings[ro.robot].start_step:   # the prior: nothing predicted
                assert e.controls == []
                continue
            ctl = {c[0]: c for c in e.controls}
            name, u, M, gap = ctl[ro.variable.name]
            j = e.step - 1   # the sample of interval (t_{k-1}, t_k] is stamped t_k
            if not 0 <= j < len(ro.v):
                continue
            if gap:
                gaps += 1
                continue
            compared += 1
            assert abs(u[0] - ro.v[j]) < 1e-12 and abs(u[1] - ro.omega[j]) < 1e-12, (ro.robot, e.step, u)
            assert np.allclose(M, np.diag(np.square(ro.std)), atol=1e-15)
        print("%s: %d steps predicted with the simulator's odometry, %d gaps" % (ro.robot, compared, gaps))
        assert compared >= 150 and gaps <= 3, (ro.robot, compared, gaps)
    d = _diag(data, "robot1")
    got = {k: int(d.get("controls/rejected:%s" % k, 0)) for k in GARBAGE}
    print("robot1 control rejections:", got, "stamps from", start)
    assert got == dict.fromkeys(GARBAGE, N_EACH), got
    for r in ("robot2", "robot3"):
        assert not any(k.startswith("controls/rejected") and int(v) for k, v in _diag(data, r).items()), r


def test_the_nonlinear_team_replays_exactly(jackal):
    sc, data = jackal
    for r, c in check_replay(data, sc).items():
        print(c.line())
        assert c.ok and c.steps >= 150, c.line()


def _oracle(sc, data):
    """OracleEKF on the recorded measurements and controls, from the team's first start step."""
    raw = sc.raw
    recs = {r: {e.step: e for e in data.estimates[r]} for r in sc.robots}
    meas = {r: {m.key: m for m in data.measurements[r]} for r in sc.robots}
    starts = {r: min(recs[r]) for r in sc.robots}   # a robot that joined late (a loaded machine) brings its prior
    first = min(starts.values())
    last = min(max(v) for v in recs.values())
    ekf = OracleEKF(raw)
    out = {}
    for k in range(first + 1, last + 1):
        controls = {}
        for r in sc.robots:
            if k in recs[r] and k > starts[r]:
                for name, u, M, _ in recs[r][k].controls:
                    controls.setdefault(name, (u, M))
        for name in ekf.names:   # not yet predicted by any robot (a late robot's pose): no motion known
            if ekf.kind[name] == "unicycle" and name not in controls:
                controls[name] = (np.zeros(2), np.diag([1.0, 1.0]))   # the intake's gap fallback
        ekf.predict(controls)
        for r in sc.robots:
            if k == starts[r] and k > first:
                for name in raw["robots"][r]["variables"]:
                    ekf.observe_prior(name)
        zs = []
        for r in sc.robots:
            sensors = raw["robots"][r]["sensors"]
            for key in (recs[r][k].measurements if k in recs[r] else ()):
                m = meas[r][key]
                if m.sensor == "range_bearing_landmarks":
                    lm = next(s for s in sensors if s["type"] == m.sensor)["landmarks"][m.landmark]
                    zs.append((m.variables[0], tuple(lm), m.value, m.cov.reshape(2, 2)))
                else:
                    zs.append((m.variables[0], m.variables[1], m.value, m.cov.reshape(2, 2)))
        ekf.update(zs)
        out[k] = (ekf.x.copy(), ekf.P.copy())
    return ekf, out


def test_the_centralized_reference_is_the_oracle_ekf_on_the_recorded_inputs(jackal):
    sc, data = jackal
    scope, cen = centralized_on_bag(data, sc)
    ekf, ora = _oracle(sc, data)
    idx = scope.indices([sc.variable(n) for n in ekf.names])
    worst_mean = worst_cov = 0.0
    for k, (x, P) in ora.items():
        mu, C = cen[k].mean[idx], cen[k].cov[np.ix_(idx, idx)]
        d = mu - x
        for n in ekf.names:
            if ekf.kind[n] == "unicycle":
                o = ekf.off[n] + 2
                d[o] = (d[o] + math.pi) % (2 * math.pi) - math.pi
        worst_mean = max(worst_mean, float(np.max(np.abs(d) / np.sqrt(np.diag(P)))))
        worst_cov = max(worst_cov, float(np.max(np.abs(np.sqrt(np.diag(C) / np.diag(P)) - 1.0))))
    print("centralized vs oracle EKF: mean within %.3g sigma, standard deviations within %.3g" % (worst_mean,
                                                                                                 worst_cov))
    assert worst_mean < 0.05 and worst_cov < 0.02, (worst_mean, worst_cov)


def test_each_robot_is_within_the_centralized_filter_as_the_same_team_offline(jackal):
    """Against the centralized filter, a robot of an extended (linearizing) team can claim a little more
    than the centralized filter in some direction: each linearizes at its own estimate, the centralized
    filter at a better one (docs/conservative.md, "Nonlinear teams"). The ROS layer adds nothing to
    that: the worst direction over ROS is the one of the same team re-run offline on the same inputs
    (``fgddf replay BAG --rule hs_cf``: an ideal network), the typical step is within 1 % of it, and the RMSE is
    close to the centralized filter's."""
    from fgddf_ros.analysis.replay import rerun
    sc, data = jackal
    truth = from_bag_data(data)
    res = compare_to_centralized(data, sc, truth=truth)
    offline = compare_to_centralized(data, sc, truth=truth, estimates=rerun(data, sc)[0])
    # the offline team fuses every message within its step; over ROS one may come late on a loaded machine
    not_fused = [(s, a.step, a.reason) for (_, s), acks in data.acks.items() for a in acks if not a.fused]
    print("messages not fused over ROS:", not_fused[:10])
    for r, d in res.items():
        print(r, "worst direction %.4f (median %.5f; offline %.4f), target RMSE / centralized %.3f, per variable %s"
              % (d["worst_direction_max"], d["worst_direction_median"], offline[r]["worst_direction_max"],
                 d["target_rmse_to_centralized"], {k: round(v, 3) for k, v in d["rmse_to_centralized"].items()}))
        assert d["steps"] >= 150
        if not not_fused:
            # 1e-2, not round-off: the middle robot fuses its two neighbours' messages in their arrival
            # order over ROS, the ideal network in a fixed one. The first exchanges of a dynamic link
            # are intersections, and the second one in a step intersects with the marginal the first
            # changed, so the fused joint depends on the order and the channel keeps it. Measured
            # 1.0066003 against 1.0065647 offline, and 1.0708 against 1.0665 (4.0e-3) in a CI run
            # with every message fused. ROS equal to the engine on its own order is the replay test.
            assert d["worst_direction_max"] <= offline[r]["worst_direction_max"] * (1 + 1e-2), (r, d, offline[r])
        # The worst step is the extended filters' own over-confidence, a property of the inputs, not of
        # the ROS layer: it is checked above against the same team offline, never against a fixed
        # number (measured 1.008-1.09 in most runs, 1.1924 both over ROS and offline in a CI run whose
        # measurements fell into other steps). The typical step is within 1 % (medians <= 1.0020).
        assert d["worst_direction_median"] <= 1.01, (r, d)
        assert d["target_rmse_to_centralized"] <= 1.2, (r, d)
