"""ROS 1 integration: real roscore (private loopback port), real roslaunch, rospy and rosbag.

Every process started here is stopped by the fixtures (process groups), and every wait
is bounded in time.
"""
import math
import os
import subprocess
import time

import numpy as np
import yaml
import pytest

from fgddf_ros.ros import processes
from fgddf_ros.analysis.bagio import read_bag
from fgddf_ros.analysis.evaluate import publish_delays, scenario_of
from fgddf_ros.analysis.replay import REPLAY_RTOL, ReplayCheck, reconstruct
from fgddf_ros.scenario.loader import load_scenario
from fgddf_ros.programs.experiment import default_warmup

from conftest import CONFIG, ROOT, require_ros, wait_until

require_ros()

HW = os.path.join(CONFIG, "hardware_2r5t.yaml")
LAUNCH = os.path.join(ROOT, "launch")
NODE = os.path.join(ROOT, "nodes", "fusion_node")


def start_time_in(seconds, dt=0.1):
    return math.ceil((time.time() + seconds) / dt) * dt


def run_experiment(env, d, name, duration=5.0, **args):
    """Run launch/experiment.launch for ``duration`` s of steps; returns the bag path."""
    bag = os.path.join(d, name + ".bag")
    # every node up, and the pattern recorder subscribed (it polls the master each second), before step 0
    start = start_time_in(default_warmup(2))
    a = {"config": HW, "start_time": "%.3f" % start, "duration": duration, "bag": bag}
    a.update(args)
    launch = processes.roslaunch(os.path.join(LAUNCH, "experiment.launch"), a, env, os.path.join(d, name + ".log"))
    try:
        end = start + duration + 1.5
        while time.time() < end:
            assert launch.alive(), launch.output()[-3000:]
            time.sleep(0.2)
    finally:
        launch.stop()
    assert os.path.exists(bag), launch.output()[-3000:]
    return bag


@pytest.fixture(scope="module")
def hs_cf_bag(ros_master):
    env, d = ros_master
    return run_experiment(env, d, "hs_cf_p1", rule="hs_cf", success_prob=1.0, seed=3)


@pytest.fixture(scope="module")
def p0_bag(ros_master):
    env, d = ros_master
    return run_experiment(env, d, "hs_cf_p0", rule="hs_cf", success_prob=0.0, conservative="none", seed=4)


def test_robot_launch_topics_params_and_types(ros_master, rospy_node):
    import rosgraph
    env, d = ros_master
    launch = processes.roslaunch(os.path.join(LAUNCH, "robot.launch"),
                                 {"robot": "robot1", "config": HW, "start_time": "%.3f" % start_time_in(1.0)},
                                 env, os.path.join(d, "robot1.log"))
    try:
        master = rosgraph.Master("/fgddf_tests")
        expected_pub = {"/robot1/estimate": "fgddf_ros/Estimate",
                        "/robot1/fusion/to_robot2": "fgddf_ros/FusionMessage",
                        "/robot1/fusion/ack_to_robot2": "fgddf_ros/FusionAck",
                        "/robot1/targets/T1": "geometry_msgs/PoseWithCovarianceStamped",
                        "/robot1/targets/T3": "geometry_msgs/PoseWithCovarianceStamped",
                        "/robot1/ellipses": "visualization_msgs/MarkerArray",
                        "/robot1/settings": "std_msgs/String",
                        "/robot1/measurements": "fgddf_ros/Measurement",
                        "/diagnostics": "diagnostic_msgs/DiagnosticArray"}

        def ready():
            pubs, subs, _ = master.getSystemState()
            return {t for t, _ in pubs} >= set(expected_pub) and \
                {t for t, _ in subs} >= {"/robot1/measurements", "/robot2/fusion/to_robot1",
                                         "/robot2/fusion/ack_to_robot1", "/vrpn_client_node/target1/pose",
                                         "/vrpn_client_node/jackal1/pose"}
        wait_until(ready, 30, "robot1's topics")
        types = dict(master.getTopicTypes())
        for t, ty in expected_pub.items():
            assert types[t] == ty, t
        assert master.getParam("/robot1/fusion/robot") == "robot1"
        assert master.getParam("/robot1/fusion/scenario") == HW
        assert master.getParam("/robot1/vicon/robot") == "robot1"
        pubs, subs, _ = master.getSystemState()
        assert "/robot1/fusion" in dict(pubs)["/robot1/estimate"]
        assert "/robot1/vicon" in dict(pubs)["/robot1/measurements"]
        assert "/robot1/fusion" in dict(subs)["/robot1/measurements"]
        assert not any(t.startswith("/robot1/fusion/to_robot3") for t in dict(pubs))
    finally:
        assert launch.stop() is not None


def test_views_are_built_for_a_subscriber_and_match_the_estimate(ros_master, rospy_node):
    """``targets/<T>`` and ``ellipses`` are built only while subscribed (docs/ros.md): a listener gets
    them, each the fused estimate's block of that target at the same stamp, and every ellipse point
    on the 2-sigma contour of that block (the oracle: (q - mu)^T P^-1 (q - mu) = 4)."""
    from fgddf_ros.msg import Estimate
    from geometry_msgs.msg import PoseWithCovarianceStamped
    from visualization_msgs.msg import MarkerArray
    env, d = ros_master
    got = {"est": [], "pose": [], "ell": []}
    subs = [rospy_node.Subscriber("/robot1/estimate", Estimate, got["est"].append),
            rospy_node.Subscriber("/robot1/targets/T1", PoseWithCovarianceStamped, got["pose"].append),
            rospy_node.Subscriber("/robot1/ellipses", MarkerArray, got["ell"].append)]
    launch = processes.roslaunch(os.path.join(LAUNCH, "robot.launch"),
                                 {"robot": "robot1", "config": HW, "start_time": "%.3f" % start_time_in(2.0)},
                                 env, os.path.join(d, "robot1_views.log"))
    try:
        wait_until(lambda: len(got["pose"]) >= 5 and len(got["ell"]) >= 5 and len(got["est"]) >= 5, 40,
                   "robot1's estimate and views")
    finally:
        for sub in subs:
            sub.unregister()
        assert launch.stop() is not None
    sc = load_scenario(HW)
    pos = list(sc.specs[sc.variable("T1")].position)   # T1's (x, y) within its block
    est = {m.header.stamp.to_nsec(): m for m in got["est"]}
    checked = 0
    for pose, ell in zip(got["pose"], got["ell"]):
        e = est.get(pose.header.stamp.to_nsec())
        if e is None:
            continue
        names = list(e.variables)
        off = sum(e.dims[:names.index("T1")])
        n = int(sum(e.dims))
        mean = np.array(e.mean)
        cov = np.array(e.covariance).reshape(n, n)
        idx = [off + i for i in pos]
        mu, P = mean[idx], cov[np.ix_(idx, idx)]
        assert [pose.pose.pose.position.x, pose.pose.pose.position.y] == pytest.approx(mu, abs=1e-9)
        C = np.array(pose.pose.covariance).reshape(6, 6)
        np.testing.assert_allclose(C[:2, :2], P, rtol=1e-9, atol=1e-12)
        marker = [m for m in ell.markers if m.text == "T1"]
        assert len(marker) == 1 and ell.markers[0].header.stamp == pose.header.stamp
        q = np.array([[p.x, p.y] for p in marker[0].points]) - mu
        np.testing.assert_allclose(np.einsum("ij,jk,ik->i", q, np.linalg.inv(P), q), 4.0, rtol=1e-6)
        checked += 1
    assert checked >= 3


@pytest.mark.parametrize("case, args, param", [
    ("missing_robot", {"_scenario": HW}, "robot"),
    ("unknown_robot", {"_scenario": HW, "_robot": "robot7"}, "robot"),
    ("unknown_rule", {"_scenario": HW, "_robot": "robot1", "_rule": "hs_xx"}, "rule"),
    ("bad_probability", {"_scenario": HW, "_robot": "robot1", "_success_prob": 1.5}, "success_prob"),
    ("missing_scenario_file", {"_scenario": "/nonexistent.yaml", "_robot": "robot1"}, "scenario"),
])
def test_bad_parameters_end_the_node_naming_the_parameter(ros_master, case, args, param):
    env, d = ros_master
    node = "bad_%s" % case            # a fresh private namespace: private params outlive a node
    name = "/%s/%s" % (node, param)
    cmd = [NODE, "__name:=%s" % node] + ["%s:=%s" % kv for kv in args.items()]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out.stdout + out.stderr
    assert name in out.stderr, out.stderr


def test_replay_equivalence_hs_cf(hs_cf_bag):
    """The estimates the nodes published equal the offline engine fed the same recorded
    measurements and fusion messages (to 1e-9)."""
    bag = read_bag(hs_cf_bag)
    sc = scenario_of(bag)
    fused = 0
    for robot in ("robot1", "robot2"):
        check = ReplayCheck(robot)
        res = reconstruct(bag, sc, robot, check)
        assert len(res) >= 40
        assert check.scaled <= REPLAY_RTOL, check.line()   # tolerance: tests/analysis/test_bags.py
        # every step was published twice: before fusion (estimate_local, replayed above too) and fused,
        # the first before the second. The fused one follows as soon as the exchange is complete (a few
        # ms on loopback), on another topic: the recorder's threads may receive the two in either
        # order, so the check is the median gap and a bound on any inversion
        assert check.steps_local >= 40, check.line()
        local = {e.step: e for e in bag.local_estimates[robot]}
        both = [e for e in bag.estimates[robot] if e.step in local]
        gaps = [e.received - local[e.step].received for e in both]
        assert len(both) >= 40 and np.median(gaps) >= 0 and min(gaps) >= -0.1, sorted(gaps)[:5]
        assert all(local[e.step].phase == "local" and e.phase == "fused" for e in both)
        # a step is processed at its time at the earliest and t_k + latency at the latest (plus the
        # scheduling delay of a loaded machine), earlier than that when its inputs were in
        lat = bag.settings[robot].latency
        early = [e.processed - e.stamp for e in bag.local_estimates[robot] if e.processed]
        assert len(early) >= 40 and min(early) >= -1e-4 and max(early) <= lat + 0.5, (min(early), max(early))
        assert all(local[e.step].processed == e.processed for e in both)
        assert sum(1 for d in early if d < lat - 1e-3) >= 1, sorted(early)[:5]
        assert publish_delays(bag)[robot]["processed"]["n"] == len(early)
        fused += sum(len(rec.fused) for rec in res)
        assert sum(1 for rec in res if rec.measurements) >= 30
    assert fused >= 60
    # a recorder that connected late misses a robot's first messages: the replay still follows the
    # node (each Estimate says what it sent and which acks it applied) and equals the recording
    sent = bag.fusion[("robot1", "robot2")]
    bag.fusion[("robot1", "robot2")] = sent[10:]
    check = ReplayCheck("robot1")
    reconstruct(bag, sc, "robot1", check)
    # compared: the remaining recorded messages of the steps whose estimate the bag holds (the recorder
    # may stop before the last step's estimate is out)
    steps = {e.step for e in bag.estimates["robot1"]}
    expected = sum(1 for m in sent[10:] if m.step in steps)
    assert check.scaled <= REPLAY_RTOL and expected - 1 <= check.messages <= expected, (expected, check.line())
    bag.fusion[("robot1", "robot2")] = sent
    # after a complete exchange both robots hold the same marginal of the common target
    e1 = {e.step: e for e in bag.estimates["robot1"]}
    e2 = {e.step: e for e in bag.estimates["robot2"]}
    both = [k for k in e1 if k in e2 and e1[k].fused and e2[k].fused]
    assert both
    k = both[len(both) // 2]

    def t3(e):
        s = e.block("T3")
        return e.mean[s], e.cov[s, s]
    np.testing.assert_allclose(t3(e1[k])[1], t3(e2[k])[1], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(t3(e1[k])[0], t3(e2[k])[0], rtol=1e-9, atol=1e-9)


def test_success_prob_zero_equals_the_isolated_filter(p0_bag):
    bag = read_bag(p0_bag)
    sc = scenario_of(bag)
    from fgddf_ros.runtime.robot import RobotRuntime
    for robot in ("robot1", "robot2"):
        rt = RobotRuntime(sc, robot, rule="isolated", conservative="none")
        meas = {m.key: rt.measurement(m.sensor, m.variables, m.landmark, m.value, m.cov)
                for m in bag.measurements[robot]}
        used = 0
        for rec in bag.estimates[robot]:
            assert rec.fused == []
            if rec.step > rt.agent.step:
                rt.agent.predict()
                ms = [meas[k] for k in rec.measurements]
                used += len(ms)
                rt.agent.update(ms) if ms else None
            order = rt.agent.scope.indices([rt.agent.scope.by_name(n) for n in rec.variables])
            mu, cov = rt.agent.moments()
            np.testing.assert_allclose(mu[order], rec.mean, rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(cov[np.ix_(order, order)], rec.cov, rtol=1e-9, atol=1e-9)
        assert used > 100
        acks = bag.acks[("robot2" if robot == "robot1" else "robot1", robot)]
        assert acks and all(not a.fused and a.reason == "dropped" for a in acks)


def _fusion_msg(FusionMsg, step, **kw):
    m = FusionMsg()
    m.sender, m.recipient, m.step, m.rule, m.seq = "robot2", "robot1", step, "hs_cf", 1000 + step
    m.variables, m.dims = ["T3"], [4]
    m.information_vector = [0.1, 0.0, 0.2, 0.0]
    m.information_matrix = np.eye(4).ravel().tolist()
    for k, v in kw.items():
        setattr(m, k, v)
    return m


def test_bad_fusion_messages_are_rejected_counted_and_change_nothing(ros_master, rospy_node):
    rospy = rospy_node
    from diagnostic_msgs.msg import DiagnosticArray
    from fgddf_ros.msg import Estimate, FusionAck
    from fgddf_ros.msg import FusionMessage as FusionMsg
    env, d = ros_master
    start = start_time_in(2.0)
    sc = load_scenario(HW)
    launch = processes.roslaunch(os.path.join(LAUNCH, "robot.launch"),
                                 {"robot": "robot1", "config": HW, "start_time": "%.3f" % start, "vicon": "false",
                                  "success_prob": 1.0, "check_publisher": "false"},   # the test publishes as robot2
                                 env, os.path.join(d, "bad_msgs.log"))
    from std_msgs.msg import String
    acks, ests, diags, settings = [], [], [], []
    subs = [rospy.Subscriber("/robot1/fusion/ack_to_robot2", FusionAck, acks.append),
            rospy.Subscriber("/robot1/estimate", Estimate, ests.append),
            rospy.Subscriber("/diagnostics", DiagnosticArray, diags.append),
            rospy.Subscriber("/robot1/settings", String, settings.append)]   # latched
    pub = rospy.Publisher("/robot2/fusion/to_robot1", FusionMsg, queue_size=20)
    try:
        wait_until(lambda: pub.get_num_connections() > 0 and len(ests) >= 3, 30, "robot1 running")
        k = ests[-1].step + 4          # a step the node reaches in ~0.4 s: bad content is checked then
        L_asym = np.eye(4)
        L_asym[0, 1] = 0.5
        bad = {
            "wrong_dims": _fusion_msg(FusionMsg, k, dims=[3]),
            "unknown_variable": _fusion_msg(FusionMsg, k, variables=["T9"]),
            "non_finite": _fusion_msg(FusionMsg, k, information_vector=[0.1, float("nan"), 0.0, 0.0]),
            "not_symmetric": _fusion_msg(FusionMsg, k + 1, information_matrix=L_asym.ravel().tolist()),
        }
        for m in bad.values():
            pub.publish(m)
        pub.publish(_fusion_msg(FusionMsg, k, sender="robot9"))      # unknown sender
        try:
            wait_until(lambda: {a.reason for a in acks} >= set(bad), 20, "negative acks for every bad message")
        except AssertionError:
            raise AssertionError("acks: %s; log: %s" % ([(a.step, a.reason) for a in acks], launch.output()[-2000:]))
        assert all(not a.fused for a in acks)
        t_diag = time.time()
        wait_until(lambda: diags and time.time() - t_diag > 1.5, 10, "diagnostics")
        kv = {x.key: x.value for x in diags[-1].status[0].values}
        for reason in bad:
            assert kv["robot2/rejected/%s" % reason] == "1", (reason, kv)
        assert kv["robot2/fused"] == "0"
        assert kv["unknown_sender"] == "1"
        # the estimates equal the prior predicted forward: nothing was fused
        # from the step the node started at (a node up after start_time joins at a later step)
        wait_until(lambda: settings, 10, "robot1's settings")
        a = sc.make_agent("robot1", conservative=None, start_step=yaml.safe_load(settings[-1].data)["start_step"])
        last = ests[-1]
        a.predict(to_step=last.step)
        order = a.scope.indices([a.scope.by_name(n) for n in last.variables])
        mu, cov = a.moments()
        np.testing.assert_allclose(np.array(last.mean), mu[order], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(np.array(last.covariance).reshape(len(order), -1), cov[np.ix_(order, order)],
                                   rtol=1e-9, atol=1e-9)
    finally:
        for s in subs:
            s.unregister()
        pub.unregister()
        launch.stop()
    log = launch.output()
    assert "rejected" in log and "non_finite" in log


def test_fusion_node_runs_on_sim_time_from_a_played_bag(ros_master, rospy_node):
    """replay.launch plays a committed bag's measurements with --clock; a fresh robot1 node
    (isolated, on /use_sim_time) steps on the bag's clock and equals the offline filter."""
    import glob
    import rosgraph
    rospy = rospy_node
    from fgddf_ros.msg import Estimate
    from fgddf_ros.runtime.robot import RobotRuntime
    env, d = ros_master
    src = [b for b in glob.glob(os.path.join(ROOT, "bags", "*.bag")) if "hs_cf_p1.0" in b][0]
    bag = read_bag(src)
    start = bag.settings["robot1"].start_time
    master = rosgraph.Master("/fgddf_tests")
    ests = []
    sub = rospy.Subscriber("/robot1/estimate", Estimate, ests.append)
    play = processes.roslaunch(os.path.join(LAUNCH, "replay.launch"),
                               {"bag": src, "rate": 2.0, "delay": 8, "topics": "/robot1/measurements"},
                               env, os.path.join(d, "play.log"))
    node = None
    try:
        wait_until(lambda: master.hasParam("/use_sim_time") and master.getParam("/use_sim_time"), 20,
                   "/use_sim_time")
        node = processes.roslaunch(os.path.join(LAUNCH, "robot.launch"),
                                   {"robot": "robot1", "config": HW, "rule": "isolated", "conservative": "none",
                                    "vicon": "false", "start_time": "%.3f" % start}, env,
                                   os.path.join(d, "simtime_node.log"))
        # connected before the bag's clock starts (the node publishes nothing until then)
        wait_until(lambda: sub.get_num_connections() > 0, 8, "the node's estimate publisher")
        wait_until(lambda: sum(1 for e in ests if e.measurement_seqs) >= 60, 60,
                   "estimates with measurements on sim time")
    finally:
        sub.unregister()
        if node is not None:
            node.stop()
        play.stop()
        master.setParam("/use_sim_time", False)
    assert all(abs(e.header.stamp.to_sec() - (start + e.step * 0.1)) < 1e-3 for e in ests)   # bag time, not wall
    sc = load_scenario(HW)
    rt = RobotRuntime(sc, "robot1", rule="isolated", conservative="none")
    meas = {m.key: rt.measurement(m.sensor, m.variables, m.landmark, m.value, m.cov)
            for m in bag.measurements["robot1"]}
    assert ests[0].step == 0 or not any(e.measurement_seqs for e in ests[:1])
    checked = 0
    for e in ests:
        if e.step > rt.agent.step:
            if e.step > rt.agent.step + 1:
                rt.agent.predict(to_step=e.step - 1)   # records before the subscription connected
            rt.agent.predict()
            ms = [meas[(s, q)] for s, q in zip(e.measurement_sources, e.measurement_seqs)]
            if ms:
                rt.agent.update(ms)
        order = rt.agent.scope.indices([rt.agent.scope.by_name(n) for n in e.variables])
        mu, cov = rt.agent.moments()
        np.testing.assert_allclose(np.array(e.mean), mu[order], rtol=1e-9, atol=1e-9,
                                   err_msg="step %d (records %s)" % (e.step, [x.step for x in ests[:12]]))
        checked += 1
    assert checked >= 60
