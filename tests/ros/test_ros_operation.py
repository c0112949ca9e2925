"""Operating the robots as a field engineer does (real roscore, roslaunch, rosbag play):

* two ``robot.launch`` on a recorded, vrpn_client_ros-shaped motion-capture bag with
  epoch stamps and a foreign body, on sim time, started before ``rosbag play --clock``
  (the README's procedure itself runs as written in test_ros_run_bag.py): every step after the
  first pose fuses, none is late;
* the same twice with the same seeds: identical measurement noise per (sensor, stamp),
  identical estimates where the message timing is the same;
* a fusion node stopped (SIGSTOP) for 5 s: the queued measurements are used, not dropped;
* SIGINT: the last step's estimate and the final diagnostics still reach a subscriber, and
  the node is gone within 1 s;
* a start time far in the future of the node's clock: a clear error naming ~start_time and the clock
  (one in the past is the epoch of the step grid: the node joins at the step due).

Every process is stopped by ``Managed.stop`` (process groups); every wait is bounded.
"""
import math
import os
import signal
import subprocess
import time
import xmlrpc.client

import numpy as np
import pytest

from fgddf_ros.ros import processes
from fgddf_ros.runtime.health import status_key
from fgddf_ros.scenario.loader import load_scenario

from conftest import CONFIG, ROOT, require_ros, wait_until

require_ros()

HW = os.path.join(CONFIG, "hardware_2r5t.yaml")
LAUNCH = os.path.join(ROOT, "launch")
NODE = os.path.join(ROOT, "nodes", "fusion_node")
DT = 0.1
#: an epoch-sized first stamp that is not a multiple of dt (as a real mocap recording)
T0 = 1765900000.037
ROBOTS = ("robot1", "robot2")


def write_mocap_bag(path, duration, rate=100.0):
    """A vrpn_client_ros-shaped bag: ``/vrpn_client_node/<body>/pose`` (PoseStamped) at ``rate`` Hz
    for the scenario's five targets, both Jackals and a body the scenario does not know."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS1_NOETIC)
    T = ts.types
    PoseStamped, Header, Time = T["geometry_msgs/msg/PoseStamped"], T["std_msgs/msg/Header"], \
        T["builtin_interfaces/msg/Time"]
    Pose, Point, Quat = T["geometry_msgs/msg/Pose"], T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"]
    bodies = ["target%d" % i for i in range(1, 6)] + ["jackal1", "jackal2", "wand"]
    n = int(round(duration * rate))
    with Writer(path) as w:
        conns = {b: w.add_connection("/vrpn_client_node/%s/pose" % b, "geometry_msgs/msg/PoseStamped",
                                     typestore=ts) for b in bodies}
        for k in range(n):
            ns = int(round(T0 * 1e9)) + int(round(k * 1e9 / rate))
            t = (ns - int(round(T0 * 1e9))) * 1e-9
            for i, b in enumerate(bodies):
                x, y = -4.0 + 0.5 * t + i, 2.0 * math.sin(0.3 * t + i)
                msg = PoseStamped(header=Header(seq=k, stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9),
                                                frame_id="world"),
                                  pose=Pose(position=Point(x=x, y=y, z=0.0), orientation=Quat(x=0.0, y=0.0, z=0.0,
                                                                                               w=1.0)))
                w.write(conns[b], ns, ts.serialize_ros1(msg, "geometry_msgs/msg/PoseStamped"))
    return [c for c in ("/vrpn_client_node/%s/pose" % b for b in bodies)]


class Collector:
    """Subscriptions of the test process to both robots' estimates and measurements and to /diagnostics."""

    def __init__(self, rospy):
        from diagnostic_msgs.msg import DiagnosticArray
        from fgddf_ros.msg import Estimate, Measurement
        self.est = {r: [] for r in ROBOTS}
        self.meas = {r: [] for r in ROBOTS}
        self.diag = {r: [] for r in ROBOTS}
        self.subs = []
        for r in ROBOTS:
            self.subs.append(rospy.Subscriber("/%s/estimate" % r, Estimate, self.est[r].append, queue_size=1000))
            self.subs.append(rospy.Subscriber("/%s/measurements" % r, Measurement, self.meas[r].append,
                                              queue_size=1000))
        self.subs.append(rospy.Subscriber("/diagnostics", DiagnosticArray, self._diag, queue_size=100))

    def _diag(self, arr):
        for st in arr.status:
            r = st.hardware_id
            if r in self.diag and status_key(st.name, r) == "fgddf/" + r:
                self.diag[r].append((time.time(), {kv.key: kv.value for kv in st.values}))

    def connected(self):
        return all(s.get_num_connections() > 0 for s in self.subs)

    def close(self):
        for s in self.subs:
            s.unregister()


def node_pid(uri_of_master, name):
    code, _, uri = xmlrpc.client.ServerProxy(uri_of_master).lookupNode("/fgddf_tests", name)
    assert code == 1, name
    return xmlrpc.client.ServerProxy(uri).getPid("/fgddf_tests")[2]


def subscribed(master, topic, node):
    _, subs, _ = master.getSystemState()
    return any(t == topic and node in nodes for t, nodes in subs)


def run_on_mocap_bag(env, d, rospy, name, duration=8.0, seed=5, stall=None, during=None, launch_args=None):
    """README procedure: robots (use_sim_time) first, then ``rosbag play --clock`` of a mocap bag.

    ``stall=(after, seconds[, lag])`` SIGSTOPs robot1's fusion node ``after`` s into the playback
    (and, with ``lag``, its Vicon node for ``lag`` s from the fusion node's SIGCONT: a producer
    scheduled late on a loaded machine);
    ``during(col)`` runs while the bag plays (e.g. a flood of garbage); ``launch_args`` are
    added to each robot.launch.
    Returns the Collector (after SIGINT to the robots, so the last estimates are in)."""
    import rosgraph
    bag = os.path.join(d, name + ".bag")
    topics = write_mocap_bag(bag, duration)
    master = rosgraph.Master("/fgddf_tests")
    col = Collector(rospy)
    robots = []
    play = None
    try:
        for r in ROBOTS:
            robots.append(processes.roslaunch(
                os.path.join(LAUNCH, "robot.launch"),
                dict({"robot": r, "config": HW, "rule": "hs_cf", "seed": seed, "use_sim_time": "true",
                      "start_time": "%.3f" % T0}, **(launch_args or {})), env,
                os.path.join(d, "%s_%s.log" % (name, r))))
        for r in ROBOTS:
            wait_until(lambda: subscribed(master, "/vrpn_client_node/target3/pose", "/%s/vicon" % r), 40,
                       "%s's Vicon node" % r)
            wait_until(lambda: subscribed(master, "/%s/measurements" % r, "/%s/fusion" % r), 40,
                       "%s's fusion node" % r)
        wait_until(col.connected, 20, "the test's subscriptions")
        wanted = [t for t in topics if not t.endswith("/wand/pose")]
        play = processes.Managed(["rosbag", "play", "--clock", "-q", "--wait-for-subscribers", bag, "--topics"]
                                 + wanted, env, os.path.join(d, name + "_play.log"))
        if stall:
            after, seconds, lag = (tuple(stall) + (0.0,))[:3]
            wait_until(lambda: any(e.step >= int(after / DT) for e in col.est["robot1"]), 30, "the stall point")
            pid = node_pid(env["ROS_MASTER_URI"], "/robot1/fusion")
            producer = node_pid(env["ROS_MASTER_URI"], "/robot1/vicon") if lag else None
            os.kill(pid, signal.SIGSTOP)
            try:
                time.sleep(seconds)
            finally:
                if producer:
                    os.kill(producer, signal.SIGSTOP)
                os.kill(pid, signal.SIGCONT)
                if producer:
                    time.sleep(lag)
                    os.kill(producer, signal.SIGCONT)
        if during:
            during(col)
        wait_until(lambda: play.proc.poll() is not None, duration + 40, "rosbag play to finish")
        # the last step the clock reaches is published only when the node stops (SIGINT flush)
        last = int(duration / DT) - 2
        wait_until(lambda: all(any(e.step >= last for e in col.est[r]) for r in ROBOTS), 10, "the last steps")
    finally:
        col.t_stop = time.time()
        for p in robots:
            assert p.stop() is not None
        if play is not None:
            play.stop()
        master.setParam("/use_sim_time", False)
        time.sleep(0.3)
        col.close()
    return col


def by_step(ests):
    out = {}
    for e in ests:
        out[e.step] = e   # a step is published once; the flush at shutdown repeats the current one
    return out


def final_counts(col, robot):
    assert col.diag[robot], "no diagnostics of %s" % robot
    return col.diag[robot][-1][1]


def _inputs(col, robot, e):
    """A step's inputs: its measurements by content (variables, stamp: the Vicon node numbers them
    in its subscriber threads' order, which differs between runs) and the fusion messages it fused."""
    by_seq = {m.seq: (tuple(m.variables), m.header.stamp.to_nsec()) for m in col.meas[robot] if m.source != "flood"}
    return sorted(by_seq.get(q) for q in e.measurement_seqs), list(e.fused_senders), list(e.fused_seqs)


def same_inputs_same_estimates(a, b):
    """Steps, from the first, at which the team's inputs were the same in runs ``a`` and ``b`` (a
    robot's messages carry its state, so every robot's inputs up to step k decide step k); asserts
    that every robot's estimate of those steps is the same to 1e-9. Returns (steps, the first
    difference or None)."""
    runs = [{r: by_step(run.est[r]) for r in ROBOTS} for run in (a, b)]
    same = 0
    for k in sorted(set.intersection(*(set(run[r]) for run in runs for r in ROBOTS))):
        diff = [r for r in ROBOTS if _inputs(a, r, runs[0][r][k]) != _inputs(b, r, runs[1][r][k])]
        if diff:   # after a timing difference the two runs may differ legitimately
            return same, (k, diff[0], [_inputs(c, diff[0], rs[diff[0]][k]) for c, rs in zip((a, b), runs)])
        for r in ROBOTS:
            x, y = runs[0][r][k], runs[1][r][k]
            d = np.abs(np.array(x.mean) - np.array(y.mean)).max()
            assert d <= 1e-9 * max(1.0, np.abs(x.mean).max()), (r, k, d)
        same += 1
    return same, None


@pytest.fixture(scope="module")
def two_runs(ros_master, rospy_node):
    env, d = ros_master
    return [run_on_mocap_bag(env, d, rospy_node, "mocap_run%d" % i) for i in (1, 2)]


def test_robots_on_a_recorded_mocap_bag_fuse_every_step(two_runs):
    col = two_runs[0]
    nb = {"robot1": "robot2", "robot2": "robot1"}
    for r in ROBOTS:
        steps = by_step(col.est[r])
        assert 0 in steps or min(steps) <= 1, sorted(steps)[:5]
        last = max(steps)
        assert last >= 78, last
        # every step after the first pose (at T0 = step 0) has measurements and fuses its neighbour
        for k in range(1, last + 1):
            e = steps.get(k)
            assert e is not None, "%s: step %d not published" % (r, k)
            assert abs(e.header.stamp.to_sec() - (T0 + k * DT)) < 1e-3   # bag time, not wall time
            assert list(e.fused_senders) == [nb[r]], (r, k, list(e.fused_senders))
            assert len(e.measurement_seqs) > 0, (r, k)
        c = final_counts(col, r)
        assert c["%s/late" % nb[r]] == "0" and c["%s/stale" % nb[r]] == "0", c
        # only the measurements of the very first pose (stamped T0 = step 0, the prior) are stale
        at_t0 = sum(1 for m in col.meas[r] if m.header.stamp.to_sec() <= T0 + 1e-4)
        n_sensors = len(load_scenario(HW).robots[r].sensors)
        assert int(c.get("measurements/stale", "0")) == at_t0 <= n_sensors, (c.get("measurements/stale"), at_t0)
        assert int(c["%s/fused" % nb[r]]) >= last


def test_same_seeds_give_identical_measurements_and_estimates(two_runs):
    a, b = two_runs
    for r in ROBOTS:
        ma = {(tuple(m.variables), m.header.stamp.to_nsec()): tuple(m.value) for m in a.meas[r]}
        mb = {(tuple(m.variables), m.header.stamp.to_nsec()): tuple(m.value) for m in b.meas[r]}
        common = set(ma) & set(mb)
        assert len(common) >= 0.95 * max(len(ma), len(mb)) and len(common) > 300, (len(ma), len(mb), len(common))
        assert all(ma[k] == mb[k] for k in common)   # bit-identical noise per (sensor, stamp)
    same, differ = same_inputs_same_estimates(a, b)
    assert same >= 40, (same, differ)   # half the run; a timing difference later is legitimate


def test_last_estimate_and_diagnostics_survive_sigint(two_runs):
    """The bag's clock ends at T0 + 7.99 s: step 79 is processed (at T0 + 7.93) but its estimate
    is published only by the shutdown flush, and the final diagnostics come after SIGINT."""
    col = two_runs[0]
    for r in ROBOTS:
        steps = by_step(col.est[r])
        assert max(steps) == 79, (r, max(steps))
        after = [c for t, c in col.diag[r] if t >= col.t_stop]
        assert after and after[-1]["step"] == "79", (r, after[-1:] and after[-1]["step"])


@pytest.mark.parametrize("lag", [0.0, 0.3], ids=["producer_running", "producer_late"])
def test_a_stalled_node_uses_the_measurements_queued_meanwhile(ros_master, rospy_node, lag):
    """After a 5 s SIGSTOP the node catches up with the measurements queued meanwhile: those in its
    socket, and those still in the producer's queue, also when the producer is scheduled ``lag``
    s after the node (a CI failure: steps caught up before the producer's queue came)."""
    env, d = ros_master
    col = run_on_mocap_bag(env, d, rospy_node, "stall%d" % (lag > 0), duration=12.0, stall=(3.0, 5.0, lag))
    steps = by_step(col.est["robot1"])
    c = final_counts(col, "robot1")
    print("stall: steps_without_fusion %s, catchups %s, measurements/stale %s, accepted %s of %d published" % (
        c["steps_without_fusion"], c["catchups"], c.get("measurements/stale"), c["measurements/accepted"],
        len(col.meas["robot1"])))
    assert int(c["steps_without_fusion"]) >= 30, c        # the stall really skipped fusion phases
    # the wait ended because every sensor had delivered, not by a silence or the 1 s bound
    assert int(c["catchup_ends/caught_up"]) >= 1 and int(c["catchup_ends/timeout"]) == 0, c
    assert int(c["catchup_ends/silent_sensor"]) == 0, c
    at_t0 = sum(1 for m in col.meas["robot1"] if m.header.stamp.to_sec() <= T0 + 1e-4)
    assert int(c.get("measurements/stale", "0")) == at_t0, c   # ... but no measurement was thrown away
    missing = [k for k in range(1, max(steps) + 1) if k in steps and not steps[k].measurement_seqs]
    # on failure, every measurement counter and the count published: lost on the way, or read late?
    assert not missing, (missing, {key: v for key, v in c.items() if key.startswith("measurements")},
                         len(col.meas["robot1"]))
    assert all(k in steps for k in range(1, max(steps) + 1))


def _fusion_node(env, d, name, **params):
    cmd = [NODE, "__name:=%s" % name, "_scenario:=%s" % HW, "_robot:=robot1"] + \
        ["_%s:=%s" % kv for kv in params.items()]
    return processes.Managed(cmd, env, os.path.join(d, name + ".log"))


def test_sigint_ends_a_waiting_node_within_one_second(ros_master):
    env, d = ros_master
    node = _fusion_node(env, d, "sigint_node", start_time="%.3f" % (time.time() + 60))
    try:
        wait_until(lambda: "waiting" in node.output(), 30, "the node to wait for step 0")
        t = time.time()
        os.killpg(node.proc.pid, signal.SIGINT)
        node.proc.wait(5)
        print("SIGINT to exit: %.3f s" % (time.time() - t))
        assert time.time() - t <= 1.0, time.time() - t
        assert node.proc.returncode == 0, node.output()[-2000:]
    finally:
        node.stop()


def test_a_neighbour_whose_team_settings_differ_is_named_in_the_log_and_the_diagnostics(ros_master, rospy_node):
    """A neighbour running another message definition and another dt cannot fuse with this robot
    (rospy drops the connection; every step would be stale): the node names both keys with both
    values, once, and the diagnostics show them until agreeing settings come."""
    import yaml
    from diagnostic_msgs.msg import DiagnosticArray
    from std_msgs.msg import String
    from fgddf_ros.msg import FusionMessage as FusionMsg
    env, d = ros_master
    diags = []

    def on_diag(m):
        diags.extend(s for s in m.status if status_key(s.name, s.hardware_id) == "fgddf/robot1")
    sub = rospy_node.Subscriber("/diagnostics", DiagnosticArray, on_diag)
    pub = rospy_node.Publisher("/robot2/settings", String, queue_size=1, latch=True)
    node = _fusion_node(env, d, "settings_node", check_publisher="false")
    try:
        own = yaml.safe_load(rospy_node.wait_for_message("/settings", String, timeout=30).data)
        assert own["fusion_message_md5"] == FusionMsg._md5sum
        theirs = dict(own, robot="robot2", neighbours=["robot1"], dt=0.2, fusion_message_md5="0" * 32)
        pub.publish(String(yaml.safe_dump(theirs)))
        wait_until(lambda: "robot2 cannot fuse with this robot" in node.output(), 30, "the node's error")
        line = next(x for x in node.output().splitlines() if "robot2 cannot fuse" in x)
        assert "fusion_message_md5: %s, here %s" % ("0" * 32, FusionMsg._md5sum) in line, line
        assert "dt: 0.2, here 0.1" in line, line

        def mismatch():
            st = diags[-1] if diags else None
            return st and {kv.key: kv.value for kv in st.values}.get("robot2/settings_mismatch")
        wait_until(lambda: mismatch() == "fusion_message_md5, dt", 30, "the diagnostics to show it")
        assert "settings of robot2 differ" in diags[-1].message and diags[-1].level >= 1
        pub.publish(String(yaml.safe_dump(dict(own, robot="robot2", neighbours=["robot1"]))))
        wait_until(lambda: mismatch() == "none", 30, "agreeing settings to clear it")
        assert "settings of robot2 agree again" in node.output()
        assert node.output().count("robot2 cannot fuse with this robot") == 1
    finally:
        node.stop()
        sub.unregister()
        pub.unregister()


@pytest.mark.parametrize("offset, words", [(1e6, "in the future")])   # a past one joins the grid
def test_unreachable_start_time_is_a_clear_error(ros_master, offset, words):
    env, d = ros_master
    name = "far_start_%d" % (offset > 0)
    cmd = [NODE, "__name:=%s" % name, "_scenario:=%s" % HW, "_robot:=robot1",
           "_start_time:=%.3f" % (time.time() + offset)]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 2, out.stdout[-2000:] + out.stderr[-2000:]
    assert "/%s/start_time" % name in out.stderr and words in out.stderr and "wall time" in out.stderr, out.stderr


def test_a_relaunched_robot_does_not_inherit_the_previous_parameters(ros_master, rospy_node):
    """Private parameters outlive a node on the master; robot.launch clears them, so a second
    launch without ``rule``/``success_prob`` gets the scenario's, not the first launch's."""
    import rosgraph
    import yaml
    from std_msgs.msg import String
    env, d = ros_master
    master = rosgraph.Master("/fgddf_tests")
    got = []
    for i, extra in enumerate(({"rule": "isolated", "success_prob": "0.0"}, {})):
        args = {"robot": "robot2", "config": HW, "vicon": "false", "start_time": "%.3f" % (time.time() + 60)}
        args.update(extra)
        launch = processes.roslaunch(os.path.join(LAUNCH, "robot.launch"), args, env,
                                     os.path.join(d, "relaunch%d.log" % i))
        try:
            wait_until(lambda: master.hasParam("/robot2/fusion/start_time"), 30, "the node's parameters")
            msg = rospy_node.wait_for_message("/robot2/settings", String, timeout=30)
            got.append(yaml.safe_load(msg.data))
        finally:
            launch.stop()
    sc = load_scenario(HW)
    assert got[0]["rule"] == "isolated" and got[0]["success_prob"] == 0.0
    assert got[1]["rule"] == sc.rule and got[1]["success_prob"] == sc.success_prob, got[1]


def _flood(rospy, n_each, on_start=None):
    """``n_each`` malformed messages of each kind - fusion message, ack, measurement, pose - for
    robot2, published at about 1000/s while the bag plays; ``on_start()`` is called just before the
    first one. Returns what was sent, by expected reason."""
    from geometry_msgs.msg import PoseStamped
    from fgddf_ros.msg import FusionAck, Measurement
    from fgddf_ros.msg import FusionMessage as FusionMsg
    pubs = {"fusion": rospy.Publisher("/robot1/fusion/to_robot2", FusionMsg, queue_size=1000),
            "ack": rospy.Publisher("/robot1/fusion/ack_to_robot2", FusionAck, queue_size=1000),
            "meas": rospy.Publisher("/robot2/measurements", Measurement, queue_size=1000),
            "pose": rospy.Publisher("/vrpn_client_node/target3/pose", PoseStamped, queue_size=1000)}
    # every subscriber connected before the first message (the test's own collector listens to
    # /robot2/measurements too; both Vicon nodes to the pose topic)
    need = {"fusion": 1, "ack": 1, "meas": 2, "pose": 2}
    wait_until(lambda: all(pubs[k].get_num_connections() >= n for k, n in need.items()), 20,
               "the flood's subscribers")
    time.sleep(0.5)
    rng = np.random.default_rng(99)
    sent = {}

    def fusion(reason, i):
        m = FusionMsg()
        m.header.stamp = rospy.Time.from_sec(T0 + 1.0)
        m.sender, m.recipient, m.step, m.rule, m.seq = "robot1", "robot2", 10, "hs_cf", 10 ** 6 + i
        m.variables, m.dims = ["T3"], [4]
        z, L = rng.normal(0, 1, 4), np.eye(4)
        if reason == "non_finite":
            z[1] = np.nan
        elif reason == "not_symmetric":
            L[0, 1] = 0.5
        elif reason == "out_of_bounds":
            L = L * 1e300
        elif reason == "step_window":
            m.step = 2 ** 32 - 1
        elif reason == "wrong_dims":
            m.dims = [3]
        elif reason == "unknown_variable":
            m.variables = ["T9"]
        elif reason == "wrong_recipient":
            m.recipient = "robot7"
        m.information_vector, m.information_matrix = z.tolist(), L.ravel().tolist()
        return m

    def measurement(reason, i):
        m = Measurement()
        m.header.stamp = rospy.Time.from_sec(T0 + 2.0)
        m.source, m.seq, m.sensor, m.variables, m.landmark = "flood", i, "bias", ["S2"], -1
        m.value, m.covariance = [1.0, 2.0], [1.0, 0.0, 0.0, 1.0]
        if reason == "rejected:non_finite":
            m.value = [float("nan"), 1.0]
        elif reason == "rejected:unknown_sensor":
            m.sensor = "sonar"
        elif reason == "rejected:wrong_dims":
            m.covariance = [1.0, 0.0, 0.0]
        elif reason == "rejected:out_of_bounds":
            m.covariance = [1e-320, 0.0, 0.0, 1e-320]
        elif reason == "rejected:future_stamp":
            m.header.stamp = rospy.Time.from_sec(T0 + 1e6)
        elif reason == "stale":
            m.header.stamp = rospy.Time.from_sec(T0 - 100.0)
        return m

    def pose(i):
        p = PoseStamped()
        p.header.stamp = rospy.Time.from_sec(T0 + 1.0 + 1e6 * (i % 3 == 2))
        p.pose.position.x = [float("nan"), 1e300, 1.0][i % 3]
        p.pose.orientation.w = 1.0
        return p

    f_reasons = ["non_finite", "not_symmetric", "out_of_bounds", "step_window", "wrong_dims", "unknown_variable",
                 "wrong_recipient", "unknown_sender"]
    m_reasons = ["rejected:non_finite", "rejected:unknown_sensor", "rejected:wrong_dims", "rejected:out_of_bounds",
                 "rejected:future_stamp", "stale"]
    if on_start:
        on_start()
    t0 = time.time()
    for i in range(n_each):
        r = f_reasons[i % len(f_reasons)]
        if r == "unknown_sender":
            m = fusion("x", i)
            m.sender = "robot9"                 # on robot1's topic, claiming another sender
            pubs["fusion"].publish(m)
        else:
            pubs["fusion"].publish(fusion(r, i))
        sent[("fusion", r)] = sent.get(("fusion", r), 0) + 1
        a = FusionAck(sender="robot1", recipient="robot2", step=int(rng.integers(0, 2 ** 31)), seq=10 ** 6 + i,
                      fused=bool(i % 2), reason="")
        pubs["ack"].publish(a)
        sent[("ack", "late_ack")] = sent.get(("ack", "late_ack"), 0) + 1
        r = m_reasons[i % len(m_reasons)]
        pubs["meas"].publish(measurement(r, i))
        sent[("meas", r)] = sent.get(("meas", r), 0) + 1
        pubs["pose"].publish(pose(i))
        sent[("pose", "rejected")] = sent.get(("pose", "rejected"), 0) + 1
        if i % 10 == 9:
            time.sleep(max(0.0, t0 + (i + 1) * 4e-3 - time.time()))   # ~250 of each kind per second
    time.sleep(1.0)
    for p in pubs.values():
        p.unregister()
    return sent


def _genuine_unused(col, robot):
    """Genuine measurements stamped after the first pose and within the processed steps that no
    estimate used (they reached the node after their step was processed)."""
    used = {(s, q) for e in col.est[robot] for s, q in zip(e.measurement_sources, e.measurement_seqs)}
    last = T0 + max(e.step for e in col.est[robot]) * DT
    return [(m.source, m.seq) for m in col.meas[robot] if m.source != "flood"
            and T0 + 1e-4 < m.header.stamp.to_sec() <= last - 1e-4 and (m.source, m.seq) not in used]


def test_a_flood_of_garbage_is_counted_and_changes_nothing(two_runs, ros_master, rospy_node):
    """10^4 malformed messages - 2,500 each of fusion messages, acks, measurements and poses - into
    the running team (check_publisher off, so that the content checks are what stops them): both
    nodes stay alive, every fusion message and measurement is counted under the reason it was
    built with, nothing forged is acked as fused, and the robots' estimates equal the clean run's
    (same seeds and bag) to 1e-9 wherever the team used the same inputs."""
    env, d = ros_master
    sent = {}
    t = {}

    def during(col):
        # robot2's clock runs (its first estimate is out): before the first /clock a node has no time
        # to hold a stamp against, so a far-future stamp cannot be told (docs/ros.md, "Integrity")
        wait_until(lambda: col.est["robot2"], 20, "robot2's first estimate")
        t["start"] = time.time()
        sent.update(_flood(rospy_node, 2500, on_start=lambda: t.update(
            step=max(e.step for r in ROBOTS for e in col.est[r]))))
        t["flood"] = time.time() - t["start"]

    col = run_on_mocap_bag(env, d, rospy_node, "flood", duration=14.0, during=during,
                           launch_args={"check_publisher": "false"})
    assert sum(sent.values()) == 10000 and t["flood"] <= 60.0, (sent, t)
    c = final_counts(col, "robot2")
    for (kind, reason), n in sent.items():
        if kind == "fusion":
            key = "unknown_sender" if reason == "unknown_sender" else "robot1/rejected/%s" % reason
            # a stall of the node (catchups) is the one known way to lose some (rospy's queue)
            assert int(c.get(key, 0)) == n, (reason, n, c.get(key), "catchups", c.get("catchups"))
        elif kind == "meas":
            # stale besides the flood's: the genuine measurements of the first pose (the prior's step) and,
            # on a loaded machine, genuine ones that reached the node after their step (used by no estimate)
            extra = (sum(1 for m in col.meas["robot2"] if m.source != "flood" and m.header.stamp.to_sec() <= T0 + 1e-4)
                     + len(_genuine_unused(col, "robot2"))) if reason == "stale" else 0
            assert int(c.get("measurements/%s" % reason, 0)) == n + extra, \
                (reason, n, {k: v for k, v in c.items() if k.startswith("measurements/")})
    assert int(c["robot1/late_ack"]) >= sent[("ack", "late_ack")]
    clean = two_runs[0]
    # the garbage poses (x = NaN or 1e300 at T0 + 1, or stamped 10^6 s ahead) made no measurement and
    # suppressed none (a forged stamp taken by the rate limiter would): every measurement is within
    # the arena, stamped on the bag's 100 Hz grid, and there are as many as in the clean run. Which
    # poses the rate limit takes depends on arrival (a pose dropped under load shifts the phase), so
    # the two runs' sets are compared by count, and bit-identical where both have a measurement
    genuine = lambda col_: {(tuple(m.variables), m.header.stamp.to_nsec()): tuple(m.value) for m in col_.meas["robot2"]
                            if m.source != "flood" and m.header.stamp.to_sec() <= T0 + 7.9}
    flood_run, clean_run = genuine(col), genuine(clean)
    t0_ns = int(round(T0 * 1e9))
    # (to 10 us: the Vicon node's stamps pass through float seconds)
    off_grid = [(k, v) for k, v in flood_run.items()
                if not np.all(np.abs(v) < 1e3) or abs((k[1] - t0_ns + 10 ** 4) % 10 ** 7 - 10 ** 4) > 10 ** 4]
    assert not off_grid, off_grid[:3]
    common = set(flood_run) & set(clean_run)
    assert len(flood_run) >= 0.95 * len(clean_run), (len(flood_run), len(clean_run), len(common))
    assert all(flood_run[k] == clean_run[k] for k in common)
    same, differ = same_inputs_same_estimates(clean, col)
    print("flood: the team's inputs were the same for %d steps (the flood began after step %d); then %s"
          % (same, t["step"], differ))
    # the equal estimates reach past the flood's start: at least one step processed while the flood
    # ran (from t["step"] + 1 on). After that the flood's load may delay a genuine measurement past
    # its step (a timing difference, after which the runs may differ legitimately): the flood run
    # then used only genuine measurements
    first = min(set.intersection(*(set(by_step(run.est[r])) for run in (clean, col) for r in ROBOTS)))
    assert first + same >= t["step"] + 2, (first, same, t["step"],
                                           "first step with other inputs (step, robot, clean / flood):", differ)
    if differ is not None:   # (None: a measurement of the flood's source, which by_seq leaves out)
        (_, _, _), (m_flood, _, _) = differ[2]
        assert None not in m_flood, differ
    assert not any(seq >= 10 ** 6 for e in col.est["robot2"] for seq in e.fused_seqs)
    print("flood: %d messages in %.1f s; robot2 counted %s" % (sum(sent.values()), t["flood"],
          {k: v for k, v in c.items() if "rejected" in k or k in ("unknown_sender", "robot1/late_ack")}))
