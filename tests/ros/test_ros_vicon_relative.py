"""The Vicon node's range-bearing measurements over a real ROS master, from the mocap simulator.

The mocap simulator publishes config/jackal_3r4t_nonlinear.yaml's bodies (robots moving with their
simulated pose and yaw, all bodies stamped exactly t_k) and one Vicon node (robot1) turns them into
measurements. Checked against an oracle computed here from the poses the test itself received:
range = hypot, bearing = atan2(dy, dx) - yaw (yaw = 2 atan2(q_z, q_w) of the yaw quaternion),
wrapped by hand, plus the noise recomputed from the documented seed
``[seed, robot index, model index, sec, nsec]``. robot1's T2 sensor has a sensing range of 1 mm
(never within it: none published, each counted ``out_of_range``), its landmarks 9 m (published
exactly when within it). Garbage poses (NaN position, NaN and zero quaternions, a target pose
with no robot pose near its stamp) are counted per reason and produce nothing.
"""
import math
import os
import time

import numpy as np
import pytest
import yaml

from fgddf_ros.ros import processes

from conftest import CONFIG, ROOT, require_ros, wait_until
from oracles import wrapped

require_ros()

JACKAL = os.path.join(CONFIG, "jackal_3r4t_nonlinear.yaml")
NODES = os.path.join(ROOT, "nodes")
SEED = 17
DT = 0.1
LANDMARK_RANGE = 9.0
PREFIX = "/vrpn_client_node"
GARBAGE = "garbage"   # frame_id of the poses the test injects


def noise(R, model_index, sec, nsec):
    """The documented noise draw of robot1 (robot index 0)."""
    rng = np.random.default_rng([SEED, 0, model_index, sec, nsec])
    return np.linalg.cholesky(R) @ rng.standard_normal(2)


def _master_lists(master, topic, node, kind):
    pubs, subs, _ = master.getSystemState()
    return any(t == topic and node in nodes for t, nodes in (subs if kind == "sub" else pubs))


@pytest.fixture(scope="module")
def run(ros_master, rospy_node, tmp_path_factory):
    import rosgraph
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    from fgddf_ros.msg import Measurement
    rospy = rospy_node
    env, _ = ros_master
    d = str(tmp_path_factory.mktemp("vicon_relative"))
    with open(JACKAL) as f:
        raw = yaml.safe_load(f)
    raw["robots"]["robot1"]["sensors"][0]["max_range"] = LANDMARK_RANGE
    raw["robots"]["robot1"]["sensors"][2]["max_range"] = 0.001   # T2: never within 1 mm
    for s in raw["robots"]["robot1"]["sensors"]:   # no blind zone here: every cut is max_range's
        s.pop("min_range", None)
    cfg = os.path.join(d, "jackal_cut.yaml")
    with open(cfg, "w") as f:
        yaml.safe_dump(raw, f)
    poses = {b: [] for b in ("jackal1", "target1", "target2")}
    meas, diag = [], []
    subs = [rospy.Subscriber("%s/%s/pose" % (PREFIX, b), PoseStamped, poses[b].append, queue_size=1000)
            for b in poses]
    subs.append(rospy.Subscriber("/robot1/measurements", Measurement, meas.append, queue_size=1000))

    def on_diag(arr):
        for st in arr.status:
            if st.hardware_id == "robot1" and st.name.endswith("vicon: measurements"):
                diag.append({kv.key: kv.value for kv in st.values})
    subs.append(rospy.Subscriber("/diagnostics", DiagnosticArray, on_diag, queue_size=100))
    own_pub = rospy.Publisher("%s/jackal1/pose" % PREFIX, PoseStamped, queue_size=10)
    t1_pub = rospy.Publisher("%s/target1/pose" % PREFIX, PoseStamped, queue_size=10)
    master = rosgraph.Master("/fgddf_tests")
    # the session's master keeps the private parameters of earlier tests' /robot1/vicon (a launch with
    # another ~topic_prefix, test_ros_trust's): this node starts from its command line and the scenario
    if master.hasParam("/robot1/vicon"):
        master.deleteParam("/robot1/vicon")
    vicon = processes.Managed([os.path.join(NODES, "vicon_measurement_node"), "__ns:=/robot1", "__name:=vicon",
                               "_scenario:=%s" % cfg, "_robot:=robot1", "_seed:=%d" % SEED,
                               "_topic_prefix:=%s" % PREFIX,
                               "_sensor_min_period:=0.0", "_diagnostics_period:=0.3"], env,
                              os.path.join(d, "vicon.log"))
    sim = None
    injected = []
    try:
        for b in ("jackal1", "target1", "target2"):
            wait_until(lambda: _master_lists(master, "%s/%s/pose" % (PREFIX, b), "/robot1/vicon", "sub"), 40,
                       "the Vicon node's subscription to %s" % b)
        wait_until(lambda: own_pub.get_num_connections() > 0 and t1_pub.get_num_connections() > 0 and
                   subs[3].get_num_connections() > 0, 20, "the connections")
        start = math.ceil((time.time() + 2.5) / DT) * DT
        sim = processes.Managed([os.path.join(NODES, "mocap_sim_node"), "__name:=mocap_sim", "_scenario:=%s" % cfg,
                                 "_seed:=3", "_start_time:=%.3f" % start, "_duration:=4.0"], env,
                                os.path.join(d, "mocap_sim.log"))
        wait_until(lambda: len(poses["jackal1"]) >= 15, 40, "the simulated poses")

        def garbage(pub, stamp, xy=(0.0, 0.0), q=(0.0, 0.0, 0.0, 1.0)):
            m = PoseStamped()
            m.header.stamp = rospy.Time.from_sec(stamp)
            m.header.frame_id = GARBAGE
            m.pose.position.x, m.pose.position.y = xy
            m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z, m.pose.orientation.w = q
            pub.publish(m)
            injected.append(m.header.stamp.to_nsec())

        now = poses["jackal1"][-1].header.stamp.to_sec()
        garbage(own_pub, now + 0.013, xy=(float("nan"), 1.0))                        # non_finite position
        garbage(own_pub, now + 0.027, q=(0.0, 0.0, float("nan"), 1.0))               # non_finite quaternion
        garbage(own_pub, now + 0.041, xy=(1.0, 1.0), q=(0.0, 0.0, 0.0, 0.0))         # bad_quaternion
        garbage(t1_pub, now - 1.007, xy=(1.0, 1.0))                                  # no_robot_pose
        wait_until(lambda: sim.proc.poll() is not None, 30, "the mocap simulator to finish")
        n = len(diag)
        wait_until(lambda: len(diag) >= n + 2, 10, "the last diagnostics")
        assert vicon.alive(), vicon.output()[-3000:]
    finally:
        if sim is not None:
            sim.stop()
        assert vicon.stop() is not None
        for s in subs:
            s.unregister()
    from fgddf_ros.scenario.loader import load_scenario
    return {"sc": load_scenario(cfg), "poses": {b: [p for p in ps if p.header.frame_id != GARBAGE]
                                                for b, ps in poses.items()},
            "meas": meas, "diag": diag[-1], "injected": injected}


def _pose_xyyaw(p):
    o = p.pose.orientation
    assert abs(o.x) < 1e-12 and abs(o.y) < 1e-12   # the simulator's poses are yaw-only
    return p.pose.position.x, p.pose.position.y, 2.0 * math.atan2(o.z, o.w)


def _by_stamp(ps):
    return {p.header.stamp.to_nsec(): p for p in ps}


def _stamp_of(meas_stamp_ns, stamps):
    """The pose stamp a measurement's stamp is (the node stamps it from the pose's float time)."""
    best = min(stamps, key=lambda s: abs(s - meas_stamp_ns))
    assert abs(best - meas_stamp_ns) < 1000, (meas_stamp_ns, best)
    return best


def test_range_bearing_measurements_equal_the_oracle_from_the_published_poses(run):
    sc, meas = run["sc"], run["meas"]
    robot, t1, t2 = (_by_stamp(run["poses"][b]) for b in ("jackal1", "target1", "target2"))
    models = sc.robots["robot1"].models
    landmarks = sc.robots["robot1"].sensors[0].models
    R = np.diag([0.09, 0.0012])
    seen = {}
    for m in meas:
        assert m.source == "robot1/vicon"
        st = _stamp_of(m.header.stamp.to_nsec(), list(robot))
        x, y, yaw = _pose_xyyaw(robot[st])
        if m.sensor == "range_bearing_landmarks":
            assert list(m.variables) == ["r1"]
            assert 0 <= m.landmark < 4
            px, py = landmarks[m.landmark].landmark
            index = m.landmark
        else:
            assert m.sensor == "range_bearing_target"
            assert list(m.variables) == ["r1", "T1"], list(m.variables)   # T2 is never within range
            assert m.landmark == -1
            px, py = t1[st].pose.position.x, t1[st].pose.position.y
            index = 4
        # the model index of the noise: robot1's models in sensor order (4 landmarks, then T1, T2)
        assert models[index] is (landmarks[index] if index < 4 else sc.robots["robot1"].sensors[1].models[0])
        np.testing.assert_array_equal(np.reshape(m.covariance, (2, 2)), R)
        dx, dy = px - x, py - y
        v = noise(R, index, st // 10 ** 9, st % 10 ** 9)
        assert math.hypot(dx, dy) <= (LANDMARK_RANGE if index < 4 else 15.0)
        assert m.value[0] == pytest.approx(math.hypot(dx, dy) + v[0], abs=1e-9)
        assert m.value[1] == pytest.approx(wrapped(math.atan2(dy, dx) - yaw + v[1]), abs=1e-9)
        assert -math.pi < m.value[1] <= math.pi
        key = (index, st)
        assert key not in seen, key   # one per model and stamp
        seen[key] = m
    # every pose produced every in-range measurement (the rate limit is off here), and nothing else
    expected = set()
    for st, p in robot.items():
        x, y, _ = _pose_xyyaw(p)
        for i, lm in enumerate(landmarks):
            if math.hypot(lm.landmark[0] - x, lm.landmark[1] - y) <= LANDMARK_RANGE:
                expected.add((i, st))
        if st in t1:
            expected.add((4, st))
    assert set(seen) == expected
    assert len({i for i, _ in seen if i < 4}) >= 2   # the cut is not vacuous: landmarks in and out of range
    assert any(i == 4 for i, _ in seen)
    assert len(robot) >= 35


def test_out_of_range_points_and_bad_poses_are_counted_and_produce_nothing(run):
    sc, diag = run["sc"], run["diag"]
    robot, t2 = (_by_stamp(run["poses"][b]) for b in ("jackal1", "target2"))
    landmarks = sc.robots["robot1"].sensors[0].models
    cut = sum(1 for st, p in robot.items() for lm in landmarks
              if math.hypot(lm.landmark[0] - p.pose.position.x, lm.landmark[1] - p.pose.position.y) > LANDMARK_RANGE)
    paired_t2 = sum(1 for st in t2 if st in robot)
    assert cut > 0 and paired_t2 >= 35
    assert int(diag["out_of_range"]) == cut + paired_t2, diag
    assert int(diag["published"]) == len(run["meas"])
    assert int(diag["rejected/non_finite"]) == 2, diag
    assert int(diag["rejected/bad_quaternion"]) == 1, diag
    assert int(diag["rejected/no_robot_pose"]) == 1, diag
    for m in run["meas"]:
        ns = m.header.stamp.to_nsec()
        assert all(abs(ns - g) > 1000 for g in run["injected"]), m
