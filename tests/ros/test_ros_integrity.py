"""An impostor on the ROS master (real roscore, roslaunch, rosbag): the two-robot experiment
runs while this test process publishes confident, well-formed but wrong HS-CF messages "from
robot1" (T3 3 m off) and forged negative acks, as any node on the master could.

* default (publisher check): every forgery is counted ``unauthenticated`` by robot2, none is
  acked, none is fused; robot2's recorded estimates equal the offline engine fed only the
  genuine messages it fused (replay to REPLAY_RTOL); /diagnostics says WARN and why;
* with a team key (and the publisher check off, so that only the HMAC protects): the same.

The forged acks of the first case reuse the (step, seq) of robot2's genuine messages, so the
replay also checks that the bag reader drops what the node did not accept (by publisher).
"""
import math
import os
import time

import numpy as np
import pytest

from fgddf_ros.analysis.bagio import read_bag
from fgddf_ros.analysis.evaluate import scenario_of
from fgddf_ros.analysis.replay import REPLAY_RTOL, ReplayCheck, reconstruct
from fgddf_ros.programs.experiment import default_warmup
from fgddf_ros.ros import processes

from conftest import CONFIG, ROOT, require_ros, run_while_alive, wait_until

require_ros()

HW = os.path.join(CONFIG, "hardware_2r5t.yaml")
LAUNCH = os.path.join(ROOT, "launch")
N_FORGED = 100


def _forged(FusionMsg, step, seq):
    m = FusionMsg()
    m.header.stamp.secs = 1
    m.sender, m.recipient, m.step, m.rule, m.seq = "robot1", "robot2", step, "hs_cf", seq
    m.variables, m.dims = ["T3"], [4]
    L = np.diag([400.0, 40.0, 400.0, 40.0])                 # confident ...
    m.information_matrix = L.ravel().tolist()
    m.information_vector = (L @ np.array([3.0, 0.0, 3.0, 0.0])).tolist()   # ... and 3 m off
    m.auth = b"\x00" * 32
    return m


def run_attacked(env, d, rospy, name, colliding_acks, **args):
    from diagnostic_msgs.msg import DiagnosticArray
    from fgddf_ros.msg import Estimate, FusionAck
    from fgddf_ros.msg import FusionMessage as FusionMsg
    bag = os.path.join(d, name + ".bag")
    # every node up and connected before step 0, also on a slow machine (5 Python nodes import
    # numpy/scipy/rospy at once: about 4.5 s on 2 cores)
    start = math.ceil((time.time() + default_warmup(2)) / 0.1) * 0.1
    duration = 6.0
    a = {"config": HW, "start_time": "%.3f" % start, "duration": duration, "bag": bag, "rule": "hs_cf", "seed": 2,
         "output": "screen"}
    a.update(args)
    diags, ests = [], []
    subs = [rospy.Subscriber("/diagnostics", DiagnosticArray, diags.append, queue_size=100),
            rospy.Subscriber("/robot2/estimate", Estimate, ests.append, queue_size=100)]
    pub = rospy.Publisher("/robot1/fusion/to_robot2", FusionMsg, queue_size=200)
    pub_ack = rospy.Publisher("/robot1/fusion/ack_to_robot2", FusionAck, queue_size=200)
    launch = processes.roslaunch(os.path.join(LAUNCH, "experiment.launch"), a, env, os.path.join(d, name + ".log"))
    try:
        wait_until(lambda: pub.get_num_connections() > 0 and len(ests) > 10, 40, "robot2 running and subscribed")
        for i in range(N_FORGED):
            k = ests[-1].step
            pub.publish(_forged(FusionMsg, k + 1, 10 ** 6 + i))
            # a forged negative ack for robot2's current message (its seq is its step in this run)
            ack = FusionAck(sender="robot1", recipient="robot2", step=k, seq=k if colliding_acks else 10 ** 6 + i,
                            fused=False, reason="dropped", auth=b"\x01" * 32)
            pub_ack.publish(ack)
            time.sleep(0.02)                                 # 50 Hz for 2 s
        run_while_alive(launch, start + duration + 1.5)
    finally:
        launch.stop()
        for s in subs:
            s.unregister()
        pub.unregister()
        pub_ack.unregister()
    return bag, diags, launch.output()


@pytest.mark.parametrize("mode", ["publisher_check", "team_key"])
def test_an_impostor_changes_nothing_and_is_reported(ros_master, rospy_node, tmp_path, mode):
    env, d = ros_master
    args = {}
    if mode == "team_key":
        key = tmp_path / "team.key"
        key.write_bytes(os.urandom(32).hex().encode())
        args = {"team_key_file": str(key), "check_publisher": "false"}
    bag_path, diags, log = run_attacked(env, d, rospy_node, "impostor_" + mode, mode == "publisher_check", **args)
    bag = read_bag(bag_path)
    sc = scenario_of(bag)
    if mode == "publisher_check":   # the bag reader drops what the node did not accept as robot1's
        assert bag.foreign[("robot1", "robot2")] == 2 * N_FORGED, bag.foreign
    else:   # with the publisher check off it cannot (it has no key): the forged seqs are apart here
        assert not bag.foreign
    last = bag.diagnostics["fgddf/robot2"]
    assert last["robot1/rejected/unauthenticated"] == str(N_FORGED), last       # each forgery counted once
    assert int(last["robot1/ack_unauthenticated"]) == N_FORGED, last
    # no forgery was acked: robot2 acks exactly the genuine messages robot1 sent
    genuine = {m.seq for m in bag.fusion[("robot1", "robot2")] if m.seq < 10 ** 6}
    acked = [a.seq for a in bag.acks[("robot2", "robot1")]]
    assert set(acked) <= genuine and len(acked) == len(set(acked)), sorted(set(acked) - genuine)[:5]
    # nothing forged was fused, and robot2's estimates are the engine's on its genuine inputs
    fused = [s for e in bag.estimates["robot2"] for s in e.fused]
    assert fused and all(seq < 10 ** 6 for _, seq in fused)
    check = ReplayCheck("robot2")
    reconstruct(bag, sc, "robot2", check)
    assert check.scaled <= REPLAY_RTOL, check.line()
    assert int(last["robot1/fused"]) >= 40
    # the diagnostics said so while it happened, and the log has at most one line per reason per 5 s
    warned = [st for arr in diags for st in arr.status if st.hardware_id == "robot2" and st.level == 1
              and "unauthenticated" in st.message]
    assert warned, [st.message for arr in diags for st in arr.status if st.hardware_id == "robot2"]
    lines = [ln for ln in log.splitlines() if "robot2" in ln and "failed authentication" in ln]
    assert 1 <= len(lines) <= 4, lines
