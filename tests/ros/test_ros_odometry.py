"""The mocap simulator's robot odometry and target twists over a real ROS master.

``mocap_sim_node`` runs for 2 s of steps on ``config/sim_5r6t.yaml`` (bicycle robots, controlled
targets) with odometry noise ``truth.robots.odometry_std: [0.05, 0.02]`` added; this process
subscribes to ``/robot1/odom`` and ``/vrpn_client_node/T1/twist`` and checks every sample: stamped
on the grid at t_{k+1} = start + (k + 1) dt, frames as a Jackal's, values and covariance equal to
those of :func:`fgddf_ros.sim.odometry.simulated_odometry` of the same seed.
"""
import math
import os
import threading
import time

import numpy as np
import pytest
import yaml

from fgddf_ros.ros import processes
from fgddf_ros.scenario.loader import load_scenario
from fgddf_ros.sim.odometry import simulated_odometry
from fgddf_ros.sim.recording import simulate

from conftest import CONFIG, ROOT, require_ros, wait_until

require_ros()

MOCAP = os.path.join(ROOT, "nodes", "mocap_sim_node")
SEED, DURATION, STD = 4, 2.0, (0.05, 0.02)


@pytest.fixture(scope="module")
def received(ros_master, rospy_node, tmp_path_factory):
    """Messages of /robot1/odom and T1's twist by stamp (integer ns), the config and the start."""
    import rospy
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    env, _ = ros_master
    d = str(tmp_path_factory.mktemp("odometry"))
    with open(os.path.join(CONFIG, "sim_5r6t.yaml")) as f:
        raw = yaml.safe_load(f)
    raw["truth"]["robots"]["odometry_std"] = list(STD)
    config = os.path.join(d, "sim_5r6t_odometry.yaml")
    with open(config, "w") as f:
        yaml.safe_dump(raw, f)
    sc = load_scenario(config)
    got = {"odom": {}, "twist": {}}
    lock = threading.Lock()

    def keep(kind):
        def cb(msg):
            with lock:
                got[kind][msg.header.stamp.to_nsec()] = msg
        return cb

    subs = [rospy.Subscriber("/robot1/odom", Odometry, keep("odom")),
            rospy.Subscriber("%s/T1/twist" % sc.vicon.topic_prefix, TwistStamped, keep("twist"))]
    start = math.ceil((time.time() + 6.0) / sc.dt) * sc.dt     # node up and connected before step 0
    node = processes.Managed([MOCAP, "__name:=odometry_mocap_sim", "_scenario:=" + config, "_seed:=%d" % SEED,
                              "_start_time:=%.3f" % start, "_duration:=%g" % DURATION], env,
                             os.path.join(d, "mocap_sim.log"))
    try:
        wait_until(lambda: not node.alive() or time.time() > start + DURATION + 1.5, DURATION + 20.0,
                   "the mocap simulator's last step")
        log = open(node.log_path, errors="replace").read()
        assert "done after" in log, log[-3000:]
    finally:
        node.stop()
        for s in subs:
            s.unregister()
    with lock:
        return sc, float("%.3f" % start), {k: dict(v) for k, v in got.items()}


def _expected(sc):
    steps = int(math.ceil(DURATION / sc.dt)) + 1      # as the node computes its run length
    return steps, simulated_odometry(sc, simulate(sc, SEED, steps=steps))


def _grid(start, dt, n):
    """Integer-ns stamps of t_1 .. t_n, as the node stamps them (rospy.Time.from_sec)."""
    import rospy
    return [rospy.Time.from_sec(start + k * dt).to_nsec() for k in range(1, n + 1)]


def test_robot1_odometry_arrives_on_the_grid_with_the_pure_function_s_values(received):
    sc, start, got = received
    steps, odo = _expected(sc)
    o = next(r for r in odo.robots if r.robot == "robot1")
    grid = _grid(start, sc.dt, steps - 1)      # the poses of steps 0 .. steps - 1: samples 1 .. steps - 1
    assert sorted(got["odom"]) == grid, (len(got["odom"]), len(grid))
    for k, stamp in enumerate(grid):           # sample k: interval (t_k, t_{k+1}]
        m = got["odom"][stamp]
        assert m.header.frame_id == "robot1/odom" and m.child_frame_id == "robot1/base_link"
        assert m.twist.twist.linear.x == o.v[k] and m.twist.twist.angular.z == o.omega[k], k
        assert m.twist.twist.linear.y == m.twist.twist.linear.z == 0.0
        assert m.twist.twist.angular.x == m.twist.twist.angular.y == 0.0
        assert m.twist.twist.linear.x != o.true_v[k]            # the noise is on
        cov = list(m.twist.covariance)
        assert cov[0] == STD[0] ** 2 and cov[35] == STD[1] ** 2
        assert all(c == 0.0 for i, c in enumerate(cov) if i not in (0, 35))
        x, y, yaw = o.pose[k + 1]
        assert (m.pose.pose.position.x, m.pose.pose.position.y) == (x, y)
        assert m.pose.pose.orientation.z == pytest.approx(math.sin(yaw / 2), abs=1e-15)
        assert m.pose.pose.orientation.w == pytest.approx(math.cos(yaw / 2), abs=1e-15)


def test_a_target_twist_arrives_on_the_grid_with_its_control_velocity(received):
    sc, start, got = received
    steps, odo = _expected(sc)
    t1 = next(t for t in odo.targets if t.variable == sc.variable("T1"))
    grid = _grid(start, sc.dt, steps - 1)
    assert sorted(got["twist"]) == grid, (len(got["twist"]), len(grid))
    for k, stamp in enumerate(grid):
        m = got["twist"][stamp]
        assert m.header.frame_id == sc.vicon.frame_id
        assert (m.twist.linear.x, m.twist.linear.y) == tuple(t1.velocity[k]), k
        assert m.twist.linear.z == 0.0 and m.twist.angular.z == 0.0
    assert np.hypot(*t1.velocity.T) == pytest.approx(0.5, rel=1e-9)
