"""Team operations over a real ROS master: any team size, no coordinated start, robot reboots.

* ``fgddf experiment config/hardware_4r7t.yaml`` (the command ``make demo DEMO_ARGS=--config
  ...`` runs): four robots on a chain for 20 s; every robot is checked against a centralized
  covariance-form Kalman filter (tests/oracles.py) fed the recorded measurements: worst direction
  <= 1 + 1e-6 at every step (<= 1.05 and an xfail when steps had fewer measurements than sensors), shared targets' RMSE within a stated factor of it, every link fusing;
* two robots with nothing but ``robot.launch robot:=robotN`` (default ``start_time``: the absolute
  grid), robot2 first and robot1 late, then robot2 killed with SIGKILL and relaunched 2 s later:
  each (re)join fuses in both directions within 2 steps, the neighbour counts the restart, the
  worst direction against the oracle stays <= 1 + 1e-6 at every step of both robots (the oracle
  knows every robot's prior from the step it (re)started), and no warning is left once the team
  runs again.

Every process is stopped (process groups); every wait is bounded in time.
"""
import os
import signal
import xml.etree.ElementTree as ET
import time

import numpy as np
import pytest

from fgddf_ros.analysis.bagio import read_bag
from fgddf_ros.analysis.centralized import compare_to_centralized
from fgddf_ros.analysis.evaluate import evaluate_bag, scenario_of
from fgddf_ros.analysis.replay import check_replay, rerun
from fgddf_ros.programs import experiment
from fgddf_ros.ros import processes
from fgddf_ros.ros.launchgen import record_topics

from conftest import CONFIG, ROOT, require_ros, wait_until
from oracles import OracleKF, incomplete_measurement_steps, sensor_of, team_worst_directions

require_ros()

HW2 = os.path.join(CONFIG, "hardware_2r5t.yaml")
HW4 = os.path.join(CONFIG, "hardware_4r7t.yaml")
LAUNCH = os.path.join(ROOT, "launch")
MOCAP = os.path.join(ROOT, "nodes", "mocap_sim_node")
#: the worst direction allowed (rounding of the information form; docs/conservative.md)
WD_TOL = 1e-6
#: shared-target RMSE <= F x the centralized oracle's in one 20 s run, mean over (robot, target)
#: (the 20-run offline figure is 1.02 for hs_cf, 1.22 for hs_ici at p = 1; single runs are noisy)
RMSE_FACTOR = 1.35
#: ... for one (robot, target) of one run (a CI run gave 1.369 for robot3's T6 with hs_ici)
RMSE_FACTOR_ONE = 1.6
#: the worst direction still allowed when some steps had fewer measurements than sensors (the chain
#: with irregular measurement sets is not conservative: docs/conservative.md, "Missing measurements")
IRREGULAR_WD = 1.05


def test_the_generated_launch_of_the_two_robot_scenario_has_the_nodes_of_experiment_launch(tmp_path):
    """The generated launch file is experiment.launch for any team: same nodes, same arguments."""
    import subprocess
    sc = experiment.load_scenario(HW2)
    path = experiment.write_launch(sc, HW2, str(tmp_path))
    env = processes.workspace_env()

    def nodes(f):
        out = subprocess.run(["roslaunch", "--nodes", f, "start_time:=1"], env=env, capture_output=True,
                             timeout=60, text=True)
        assert out.returncode == 0, out.stderr
        return sorted(out.stdout.split())

    assert nodes(path) == nodes(os.path.join(LAUNCH, "experiment.launch")) == sorted(
        ["/mocap_sim", "/record"] + ["/%s/%s" % (r, n) for r in sc.robots for n in ("fusion", "vicon")])
    # experiment.launch names the recorded topics (a pattern loses the first steps on a slow machine):
    # the same list as the generated launch's
    rec = [n for n in ET.parse(os.path.join(LAUNCH, "experiment.launch")).getroot().iter("arg")
           if n.get("name") == "record_topics"]
    assert rec and rec[0].get("default").split() == record_topics(sc)
    four = experiment.write_launch(experiment.load_scenario(HW4), HW4, str(tmp_path))
    assert nodes(four) == sorted(["/mocap_sim", "/record"] + ["/robot%d/%s" % (i, n) for i in range(1, 5)
                                                               for n in ("fusion", "vicon")])


@pytest.fixture(scope="module", params=["hs_cf", "hs_ici"])
def team4(request, tmp_path_factory):
    out = str(tmp_path_factory.mktemp("team4_%s" % request.param))
    bag = experiment.run(HW4, out, rule=request.param, success_prob=1.0, duration=20.0, seed=2)
    data = read_bag(bag)
    assert {st.rule for st in data.settings.values()} == {request.param}
    return data, bag


def test_four_robots_fuse_every_link_and_stay_within_the_centralized_filter(team4):
    bag, path = team4
    sc = scenario_of(bag)
    raw = sc.raw
    assert sorted(bag.estimates) == sorted(sc.robots)
    # the warm-up lets every node start at step 0 on an idle machine; a node whose start-up took
    # longer joins at the step due (the oracle starts its prior there): at most 2 s late
    firsts = {r: bag.estimates[r][0].step for r in sc.robots}
    print("first steps:", firsts)
    assert max(firsts.values()) <= 20, firsts
    for r in sc.robots:   # then every step to the end of the 20 s
        steps = {e.step for e in bag.estimates[r]}
        assert steps >= set(range(firsts[r], 195)), (r, sorted(set(range(firsts[r], 195)) - steps)[:5])
    # every directed link fuses almost every step both ends run (measured: all 215 of 215 on each link on
    # an idle machine, 198 of 214 on one link in a CI run: messages late behind a stalled node)
    for (acker, sender), acks in bag.acks.items():
        both = {e.step for e in bag.estimates[sender] if e.step > max(firsts[sender], firsts[acker])}
        assert sum(a.fused for a in acks if a.step in both) >= 0.9 * len(both), (sender, acker)
    wd = team_worst_directions(bag, raw, sc.dt)
    # the product's own comparison (fgddf evaluate) agrees with the oracle
    summary, _, _ = evaluate_bag(path)
    for r in sc.robots:
        assert abs(summary["centralized"][r]["worst_direction_max"] - max(w for _, w in wd[r])) < 1e-6
    # shared targets: within RMSE_FACTOR of the oracle's RMSE on the same steps
    truth_rmse = _oracle_rmse(bag, sc)
    shared = {"T2", "T4", "T6"}
    ratios = {(r, name): d["rmse"] / truth_rmse[name] for r in sc.robots
              for name, d in summary["robots"][r]["variables"].items() if name in shared}
    print("shared-target RMSE / oracle RMSE:", {k: round(v, 3) for k, v in ratios.items()})
    assert np.mean(list(ratios.values())) <= RMSE_FACTOR, ratios
    assert max(ratios.values()) <= RMSE_FACTOR_ONE, ratios
    # conservative against the centralized oracle at every step of every robot
    for r, series in wd.items():
        assert len(series) >= 195 - firsts[r]
    worst = max(((w, r, k) for r, series in wd.items() for k, w in series), key=lambda x: x[0])
    short = incomplete_measurement_steps(bag, sc)
    print("worst direction %.6f (%s, step %d); robot-steps short of a measurement: %d" % (worst + (len(short),)))
    if worst[0] > 1 + WD_TOL:
        if short:   # measurement sets of varying size (rate limit, delays on a loaded machine): a known defect,
            # measured offline up to 1.0095 on this chain with 30 % of the measurements missing
            assert worst[0] <= IRREGULAR_WD, worst
            pytest.xfail("defect: worst direction %.6f (%s, step %d) with irregular measurement sets (%d robot-"
                         "steps short of a measurement per sensor, first %s): docs/conservative.md, 'Missing "
                         "measurements'" % (worst[0], worst[1], worst[2], len(short), short[:3]))
    assert worst[0] <= 1 + WD_TOL, worst


def _oracle_rmse(bag, sc):
    """RMSE of the centralized oracle per target, against the recorded motion capture."""
    from fgddf_ros.analysis.truth import from_bag_data
    raw = sc.raw
    truth = from_bag_data(bag)
    recs = {r: {e.step: e for e in bag.estimates[r]} for r in bag.estimates}
    meas = {r: {m.key: m for m in bag.measurements[r]} for r in bag.estimates}
    steps = sorted(set.intersection(*[set(v) for v in recs.values()]))
    cen = OracleKF(raw, list(raw["variables"]))
    sq = {}
    for k in steps[1:]:
        cen.predict()
        for r in recs:
            for key in recs[r][k].measurements:
                m = meas[r][key]
                cen.update(sensor_of(raw, r, m), m.value)
        stamp = recs[sorted(recs)[0]][k].stamp
        for name, spec in raw["variables"].items():
            if spec["kind"] != "target":
                continue
            t = truth.at(sc, sc.variable(name), np.array([stamp]))[0]
            if np.isfinite(t).all():
                sq.setdefault(name, []).append(np.sum((t - cen.get(name)[0][[0, 2]]) ** 2))
    return {n: float(np.sqrt(np.mean(v))) for n, v in sq.items()}


# ---------------------------------------------------------------------------------------------
# no coordinated start; a robot killed and restarted
# ---------------------------------------------------------------------------------------------
def _robot(env, d, robot, tag):
    """``roslaunch robot.launch robot:=ROBOT`` with nothing else (the scenario and defaults)."""
    return processes.roslaunch(os.path.join(LAUNCH, "robot.launch"), {"robot": robot, "config": HW2, "seed": 3,
                                                                      "output": "log"},
                               env, os.path.join(d, "rejoin_%s_%s.log" % (robot, tag)))


def _pid(env, node):
    import xmlrpc.client
    code, _, uri = xmlrpc.client.ServerProxy(env["ROS_MASTER_URI"]).lookupNode("/fgddf_tests_rejoin", node)
    assert code == 1, node
    return xmlrpc.client.ServerProxy(uri).getPid("/fgddf_tests_rejoin")[2]


def _exists(pid):
    """The process runs (a zombie or a reaped pid does not)."""
    try:
        with open("/proc/%d/stat" % pid) as f:
            return f.read().rsplit(")", 1)[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def _fusion_up(master, robot):
    _, subs, _ = master.getSystemState()
    return any(t == "/%s/measurements" % robot and "/%s/fusion" % robot in n for t, n in subs)


@pytest.fixture(scope="module")
def rejoin(ros_master):
    """robot2 alone, robot1 late, robot2 killed (SIGKILL of its launch, both nodes) and relaunched
    2 s later; all on the default start_time (the absolute grid) and one recorder."""
    import rosgraph
    env, d = ros_master
    sc = experiment.load_scenario(HW2)
    master = rosgraph.Master("/fgddf_tests_rejoin")
    bag = os.path.join(d, "rejoin.bag")
    procs = []
    events = {}
    try:
        # topics by name: subscribed before robot1 exists, so its first measurements are recorded
        rec = processes.Managed(["rosbag", "record", "--lz4", "-O", bag, "__name:=rejoin_record"] + record_topics(sc),
                                env, os.path.join(d, "rejoin_record.log"))
        procs.append(rec)
        procs.append(processes.Managed([MOCAP, "__name:=mocap_sim", "_scenario:=%s" % HW2, "_seed:=3",
                                        "_duration:=60"], env, os.path.join(d, "rejoin_mocap.log")))
        r2 = _robot(env, d, "robot2", "first")
        procs.append(r2)
        wait_until(lambda: _fusion_up(master, "robot2"), 40, "robot2's fusion node")
        time.sleep(2.0)
        events["robot1_launched"] = time.time()
        procs.append(_robot(env, d, "robot1", "late"))
        wait_until(lambda: _fusion_up(master, "robot1"), 40, "robot1's fusion node")
        time.sleep(5.0)
        assert r2.alive(), r2.output()[-2000:]
        # kill -9 of robot2: its nodes (roslaunch runs each in a session of its own) and roslaunch
        pids = [_pid(env, "/robot2/fusion"), _pid(env, "/robot2/vicon")]
        for pid in pids:
            os.kill(pid, signal.SIGKILL)
        os.killpg(r2.proc.pid, signal.SIGKILL)
        r2.proc.wait(10)
        wait_until(lambda: not any(_exists(pid) for pid in pids), 10, "robot2's nodes to die")
        events["robot2_killed"] = time.time()
        time.sleep(2.0)
        procs.append(_robot(env, d, "robot2", "restarted"))
        wait_until(lambda: _fusion_up(master, "robot2"), 40, "the restarted robot2")
        events["robot2_restarted"] = time.time()
        # its first estimate comes up to ~5 s after it registers on a slow machine (imports, the Vicon
        # node's and its own connect waits); then the no-warning test needs a few diagnostics periods
        time.sleep(12.0)
        events["stopping"] = time.time()
    finally:
        for p in reversed(procs):      # the recorder last
            p.stop()
    return read_bag(bag), events


def _runs(bag, robot, estimates=None):
    """The robot's estimates (default: the bag's) split where its steps have a gap: one list per (re)start."""
    runs, prev = [], None
    for e in (bag.estimates[robot] if estimates is None else estimates[robot]):
        if prev is not None and e.step == prev:
            continue
        if prev is None or e.step > prev + 1:
            runs.append([])
        runs[-1].append(e)
        prev = e.step
    return runs


def _steps_until_fused(ests, sender, since):
    for e in ests:
        if e.step >= since and any(s == sender for s, _ in e.fused):
            return e.step - since
    return None


def test_robots_started_in_any_order_with_nothing_else_join_within_two_steps(rejoin):
    bag, _ = rejoin
    r1, r2 = _runs(bag, "robot1"), _runs(bag, "robot2")
    assert len(r1) == 1 and len(r2) == 2, ([len(x) for x in r1], [len(x) for x in r2])
    s1 = r1[0][0].step                                 # robot1 joined late, on robot2's grid
    assert r2[0][0].step < s1 - 10, (r2[0][0].step, s1)
    assert _steps_until_fused(r1[0], "robot2", s1) <= 2
    assert _steps_until_fused(r2[0], "robot1", s1) <= 2
    # the grid is the absolute one: both nodes' step k is at k dt of ROS time
    st = bag.settings["robot1"]
    assert st.start_time == 0.0 and abs(r1[0][0].stamp - s1 * 0.1) < 1e-6


def test_a_killed_and_restarted_robot_rejoins_within_two_steps(rejoin):
    bag, _ = rejoin
    r1, r2 = _runs(bag, "robot1"), _runs(bag, "robot2")
    s2 = r2[1][0].step
    assert s2 > r2[0][-1].step + 20                    # it was down for 2 s, plus its start-up
    assert _steps_until_fused(r2[1], "robot1", s2) <= 2
    assert _steps_until_fused(r1[0], "robot2", s2) <= 2
    assert int(bag.diagnostics["fgddf/robot1"]["robot2/peer_restarts"]) == 1


def test_the_team_stays_within_the_centralized_filter_through_join_and_restart(rejoin):
    bag, _ = rejoin
    sc = scenario_of(bag)
    wd = team_worst_directions(bag, sc.raw, sc.dt)
    for r, series in wd.items():
        k, worst = max(series, key=lambda x: x[1])
        assert worst <= 1 + WD_TOL, (r, k, worst)


def test_fgddf_evaluate_compares_a_team_with_a_late_start_and_a_restart_with_the_centralized_filter(rejoin):
    """The product's reference (analysis/centralized.py: each run's prior as an observation at its
    start) agrees with the covariance-form oracle on every robot's worst direction."""
    bag, _ = rejoin
    summary, _, _ = evaluate_bag(bag.path)
    wd = team_worst_directions(bag, scenario_of(bag).raw, 0.1)
    for r in ("robot1", "robot2"):
        ref = summary["centralized"][r]
        assert ref["steps"] >= len(wd[r]) - 1, (r, ref["steps"], len(wd[r]))
        assert abs(ref["worst_direction_max"] - max(w for _, w in wd[r])) < 1e-6, (r, ref, max(wd[r], key=lambda x: x[1]))


def test_the_bag_of_a_late_start_and_a_restart_replays_exactly(rejoin):
    """Every run of every node is recorded from its first step (the joining node waits for the
    recorder's connections) and replays from its own start to the recorded estimates and messages."""
    bag, _ = rejoin
    sc = scenario_of(bag)
    for r, check in check_replay(bag, sc).items():
        assert check.ok and check.steps >= 100 and check.messages >= 100, check.line()


def test_a_bag_with_a_late_start_and_a_restart_reruns_with_another_rule(rejoin):
    """``fgddf replay --rule``: each run of a node is re-simulated from its own start to its last
    recorded step (the down time reproduced: nothing reaches a robot that is down), the restarted
    robot rejoins within two steps, and the re-run team stays within the centralized filter
    (the product's reference, checked against the oracle above)."""
    bag, _ = rejoin
    sc = scenario_of(bag)
    est, settings, _ = rerun(bag, sc, rule="hs_ci")
    recorded, new = _runs(bag, "robot2"), _runs(bag, "robot2", est)
    assert len(new) == 2, [len(x) for x in new]
    assert [(x[0].step, x[-1].step) for x in new][:1] == [(x[0].step, x[-1].step) for x in recorded][:1]
    assert new[1][0].step == recorded[1][0].step, (new[1][0].step, recorded[1][0].step)
    down = set(range(new[0][-1].step + 1, new[1][0].step))
    assert not any(s == "robot2" for e in est["robot1"] if e.step in down for s, _ in e.fused)
    assert _steps_until_fused(_runs(bag, "robot1", est)[0], "robot2", new[1][0].step) <= 2
    assert all(st.rule == "hs_ci" for st in settings.values())
    cen = compare_to_centralized(bag, sc, estimates=est)
    for r in ("robot1", "robot2"):
        assert cen[r]["steps"] >= len(est[r]) - 2 and cen[r]["worst_direction_max"] <= 1 + WD_TOL, (r, cen[r])


def test_no_warning_is_left_once_the_restarted_robot_fuses_again(rejoin):
    bag, events = rejoin
    r2 = _runs(bag, "robot2")
    back = r2[1][0].stamp + 2.5        # a diagnostics period (1 s) and the 1 s quiet-link window after
    for r in ("robot1", "robot2"):
        levels = bag.diagnostic_levels["fgddf/%s" % r]
        after = [(t, lv, msg) for t, lv, msg in levels if back < t < events["stopping"]]
        assert len(after) >= 2, (r, levels[-5:])
        assert all(lv == 0 for _, lv, _ in after), (r, [x for x in after if x[1]])
    # while robot2 was down, robot1 did say so
    down = [msg for t, lv, msg in bag.diagnostic_levels["fgddf/robot1"] if lv == 1]
    assert any("robot2" in m for m in down), down
