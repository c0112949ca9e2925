"""Teammates that go wrong while holding the team key (real roscore, roslaunch, rosbag).

* A forger with the team key (the publisher check off, standing in for a stolen key) signs one
  confident HS-CF message per step as robot1 for robot2 (sigma 0.1 m, T3 3 m off robot2's
  latest estimate, robot1's incarnation and account copied from its genuine messages). The
  reference is the same team on the same recorded measurements without the forger
  (``analysis.replay.rerun``): robot2's T3 error in the attack stays within 3x the reference's,
  and within 1.5x from 5 s after it; the forgeries are rejected over the ceiling, robot1 is
  quarantined, and /diagnostics says WARN naming robot1 while it is.
* A teammate whose config gives its target sensors an R 100 times too small: robot2 names it
  by the fusion digest's entry within 5 s of the start, its messages are rejected over the
  ceiling and it is quarantined; robot2's T3 NEES stays below twice the dimension.
"""
import math
import os
import threading
import time

import numpy as np
import yaml

from fgddf_ros.analysis.bagio import read_bag
from fgddf_ros.analysis.evaluate import scenario_of
from fgddf_ros.analysis.replay import rerun
from fgddf_ros.analysis.truth import from_bag_data
from fgddf_ros.programs.experiment import default_warmup
from fgddf_ros.ros import processes
from fgddf_ros.runtime.health import status_key

from conftest import CONFIG, ROOT, require_ros, run_while_alive, wait_until

require_ros()

HW = os.path.join(CONFIG, "hardware_2r5t.yaml")
LAUNCH = os.path.join(ROOT, "launch")
ATTACK = (3.0, 9.0)      # seconds after step 0
DURATION = 16.0


def _t3_errors(sc, bag, estimates):
    """``{step: (stamp, error [m], nees)}`` of robot2's T3 against the bag's motion-capture truth."""
    T3 = sc.variable("T3")
    truth = from_bag_data(bag)
    out = {}
    for e in estimates:
        if e.mean is None:
            continue
        b = e.block("T3")
        mu, P = e.mean[b], e.cov[b, b]
        tr = truth.at(sc, T3, [e.stamp])[0]
        if not np.isfinite(tr).all():
            continue
        d = np.array([mu[0] - tr[0], mu[2] - tr[1]])
        Pp = P[np.ix_([0, 2], [0, 2])]
        out[e.step] = (e.stamp, float(np.hypot(*d)), float(d.dot(np.linalg.solve(Pp, d))))
    return out


def _team_launch(path, mocap_config, robots, start, duration, seed, bag, topics):
    """A launch file: the mocap simulator on ``mocap_config``, one robot.launch per entry of
    ``robots`` (``{robot: (config, {arg: value})}``) and a recorder of ``topics`` (by name)."""
    inc = "".join("""
  <include file="{launch}/robot.launch"><arg name="robot" value="{r}"/> <arg name="config" value="{cfg}"/>
    <arg name="start_time" value="{start:.3f}"/> <arg name="output" value="screen"/> <arg name="seed" value="{seed}"/>
    {extra}</include>""".format(launch=LAUNCH, r=r, cfg=cfg, start=start, seed=seed,
                                extra=" ".join('<arg name="%s" value="%s"/>' % kv for kv in args.items()))
                  for r, (cfg, args) in robots.items())
    path.write_text("""<launch>
  <node pkg="fgddf_ros" type="mocap_sim_node" name="mocap_sim" output="screen">
    <param name="scenario" value="{cfg}"/> <param name="seed" type="int" value="{seed}"/>
    <param name="start_time" type="double" value="{start:.3f}"/> <param name="duration" type="double" value="{dur}"/>
  </node>{inc}
  <node pkg="rosbag" type="record" name="recorder" args="--lz4 -O {bag} {topics}"/>
</launch>
""".format(cfg=mocap_config, seed=seed, start=start, dur=duration, inc=inc, bag=bag, topics=topics))
    return str(path)


def _status(diags, robot):
    return [st for arr in diags for st in arr.status if status_key(st.name, st.hardware_id) == "fgddf/" + robot]


def test_a_key_holding_forger_costs_a_bounded_error_for_a_bounded_time(ros_master, rospy_node, tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray
    from fgddf_ros.engine import FusionMessage
    from fgddf_ros.engine.channel import Header
    from fgddf_ros.msg import Estimate
    from fgddf_ros.msg import FusionMessage as FusionMsg
    from fgddf_ros.ros import convert
    from fgddf_ros.runtime import auth
    from fgddf_ros.scenario.loader import load_scenario
    rospy = rospy_node
    env, d = ros_master
    keyfile = tmp_path / "team.key"
    keyfile.write_bytes(os.urandom(32).hex().encode())
    key = auth.load_team_key(str(keyfile))
    sc = load_scenario(HW)
    T3 = sc.variable("T3")
    bag_path = os.path.join(d, "forger.bag")
    start = math.ceil((time.time() + default_warmup(2)) / 0.1) * 0.1
    args = {"config": HW, "start_time": "%.3f" % start, "duration": DURATION, "bag": bag_path, "rule": "hs_cf",
            "seed": 3, "output": "screen", "team_key_file": str(keyfile), "check_publisher": "false"}
    diags, genuine, sent = [], {}, [0]
    lock = threading.Lock()
    pub = rospy.Publisher("/robot1/fusion/to_robot2", FusionMsg, queue_size=100)

    def on_genuine(m):   # the forger copies robot1's incarnation and account from its genuine messages
        with lock:
            genuine["last"] = m

    def on_local(e):
        # robot2 processed step e.step: one forgery for the next step, 3 m off this estimate, sent at
        # once, so that it is in robot2's buffer before robot1's genuine message of that step (a
        # forgery after the genuine one would only be a duplicate: counted, never fused)
        t = e.header.stamp.to_sec() - start
        if not ATTACK[0] <= t < ATTACK[1]:
            return
        with lock:
            g = genuine.get("last")
        names = list(e.variables)
        off = sum(dim for n, dim in zip(names[:names.index("T3")], e.dims))
        mu = np.array(e.mean[off:off + 4])
        mu[0] += 3.0
        L = np.eye(4) / 0.1 ** 2
        hdr = Header(g.prev_mode, g.prev_clean, g.incarnation, g.peer_incarnation) if g is not None else Header()
        msg = FusionMessage("robot1", "robot2", e.step + 1, "hs_cf", (T3,), L.dot(mu), L, seq=10 ** 6 + e.step,
                            stamp=e.header.stamp.to_sec() + sc.dt, header=hdr)
        out = convert.fusion_to_msg(msg, "world")
        out.auth = auth.Authenticator(key).sign(convert.fusion_fields(out))
        pub.publish(out)
        sent[0] += 1

    subs = [rospy.Subscriber("/diagnostics", DiagnosticArray, diags.append, queue_size=200),
            rospy.Subscriber("/robot1/fusion/to_robot2", FusionMsg, on_genuine, queue_size=50),
            rospy.Subscriber("/robot2/estimate_local", Estimate, on_local, queue_size=50)]
    launch = processes.roslaunch(os.path.join(LAUNCH, "experiment.launch"), args, env, os.path.join(d, "forger.log"))
    try:
        wait_until(lambda: pub.get_num_connections() > 0, 40, "robot2 subscribed to robot1's topic")
        run_while_alive(launch, start + DURATION + 1.5)   # no node dies
    finally:
        launch.stop()
        for s in subs:
            s.unregister()
        pub.unregister()
    assert sent[0] >= 40, sent
    bag = read_bag(bag_path)
    sc = scenario_of(bag)
    attacked = _t3_errors(sc, bag, bag.estimates["robot2"])
    clean_est, _, clean_diag = rerun(bag, sc)
    clean = _t3_errors(sc, bag, clean_est["robot2"])
    steps = sorted(set(attacked) & set(clean))

    def worst(res, t0, t1):
        vals = [res[k][1] for k in steps if t0 <= res[k][0] - start < t1]
        assert len(vals) >= 10 * (t1 - t0) - 5, (t0, t1, len(vals))
        return max(vals)
    during = worst(attacked, *ATTACK), worst(clean, *ATTACK)
    after = worst(attacked, ATTACK[1] + 5.0, DURATION), worst(clean, ATTACK[1] + 5.0, DURATION)
    print("forger: robot2 T3 max error in the attack %.2f m (clean %.2f), from 5 s after %.2f m (clean %.2f); "
          "%d forgeries, rejected %s" % (during + after + (sent[0], {k: v for k, v in bag.diagnostics["fgddf/robot2"].items()
                                                                   if k.startswith("robot1/rejected/")})))
    assert during[0] <= 3.0 * during[1], (during, after)
    assert after[0] <= 1.5 * after[1], (during, after)
    # nothing forged was fused; the forgeries were rejected over the ceiling and robot1 quarantined
    fused = [s for e in bag.estimates["robot2"] for s in e.fused]
    assert fused and all(seq < 10 ** 6 for _, seq in fused)
    last = bag.diagnostics["fgddf/robot2"]
    assert int(last["robot1/rejected/over_ceiling"]) >= 3, last
    assert int(last["robot1/quarantines"]) >= 1, last
    assert clean_diag["robot2"]["trust"]["links"]["robot1"]["quarantines"] == 0
    warned = [st for st in _status(diags, "robot2") if st.level == 1 and "robot1 quarantined" in st.message]
    assert warned, [st.message for st in _status(diags, "robot2")][-10:]
    # diagnostic_updater's statuses: the link's own status says it too, the step rate is checked, and
    # the shipped aggregator config files every status of the team under its robot (GenericAnalyzer rules)
    link = [st for arr in diags for st in arr.status if st.name == "robot2/fusion: link robot1"]
    assert any(st.level == 1 and "robot1 quarantined" in st.message for st in link)
    rate = [st for arr in diags for st in arr.status if st.name == "robot2/fusion: step rate"]
    assert rate and {kv.key for kv in rate[-1].values} >= {"Events in window", "Actual frequency (Hz)"}, rate[-1:]
    from oracles import aggregator_leaves
    analyzers = yaml.safe_load(open(os.path.join(CONFIG, "diagnostics_analyzers.yaml")))
    names = {st.name for arr in diags for st in arr.status if st.hardware_id in ("robot1", "robot2")}
    assert len(names) == 8, names   # per robot: status, step rate, one link, the Vicon node
    for name in names:
        leaves = aggregator_leaves(analyzers, name)
        assert len(leaves) == 1 and leaves[0].startswith("/fgddf_ros/" + name.split("/")[0] + "/"), (name, leaves)


def test_a_teammate_whose_config_is_not_the_teams_is_named_and_bounded(ros_master, rospy_node, tmp_path):
    """robot1 runs a config whose target sensors' R is 100 times too small (its Vicon node draws the
    noise of that config, and its messages claim it): robot2 names the digest's entry, rejects its
    over-confident messages and quarantines it; robot2's T3 NEES (2-D position) stays below 4."""
    from diagnostic_msgs.msg import DiagnosticArray
    rospy = rospy_node
    env, d = ros_master
    raw = yaml.safe_load(open(HW))
    for s in raw["robots"]["robot1"]["sensors"]:
        if s["type"] == "biased_position":
            s["R"] = [x / 100.0 for x in s["R"]]
    bad = tmp_path / "hardware_2r5t_robot1_R100.yaml"
    bad.write_text(yaml.safe_dump(raw))
    start = math.ceil((time.time() + default_warmup(2)) / 0.1) * 0.1
    duration = 10.0
    bag_path = os.path.join(d, "misconfigured.bag")
    topics = " ".join("/robot%d/%s" % (i, t) for i in (1, 2) for t in ("estimate", "settings", "measurements")) \
        + " /diagnostics " + " ".join("/vrpn_client_node/%s/pose" % b for b in
                                      ["target%d" % i for i in range(1, 6)] + ["jackal1", "jackal2"])
    launch_xml = _team_launch(tmp_path / "mis.launch", HW, {"robot1": (bad, {}), "robot2": (HW, {})}, start,
                              duration, 3, bag_path, topics)
    diags = []
    sub = rospy.Subscriber("/diagnostics", DiagnosticArray, diags.append, queue_size=200)
    launch = processes.roslaunch(launch_xml, {}, env, os.path.join(d, "misconfigured.log"))
    named = None
    try:
        def look():
            nonlocal named
            if named is None:
                for st in _status(diags, "robot2"):
                    kv = {x.key: x.value for x in st.values}
                    if kv.get("robot1/settings_mismatch", "none") != "none" and \
                            "fusion_digest: differs in robots.robot1.sensors" in st.message:
                        named = time.time()
        run_while_alive(launch, start + duration + 1.5, look)
    finally:
        launch.stop()
        sub.unregister()
    assert named is not None and named - start <= 5.0, (named and named - start,
                                                        [st.message for st in _status(diags, "robot2")][-5:])
    bag = read_bag(bag_path)
    last = bag.diagnostics["fgddf/robot2"]
    assert int(last["robot1/rejected/over_ceiling"]) >= 1 and int(last["robot1/quarantines"]) >= 1, last
    sc = scenario_of(bag)
    errs = _t3_errors(sc, bag, bag.estimates["robot2"])
    nees = [v[2] for k, v in errs.items() if v[0] - start > 2.0]
    print("misconfigured teammate: named %.1f s after the start; robot2 T3 NEES %.2f (dim 2); %s"
          % (named - start, np.mean(nees), {k: v for k, v in last.items() if k.startswith("robot1/")
                                             and ("rejected" in k or "quarant" in k)}))
    assert len(nees) > 50 and np.mean(nees) <= 2 * 2, np.mean(nees)


def test_a_teammate_whose_motion_capture_confuses_a_target_recovers(ros_master, rospy_node, tmp_path):
    """For 5 s robot1's motion capture (its own prefix) puts target3 at a robot's position; robot2's
    is clean. The reference is the same team offline on the same measurements with the confusion
    taken out (value - confused pose + true pose: the bias and the seeded noise stay): robot2's
    T3 error stays within 3x the reference's during the fault and 1.5x from 5 s after; robot1 is
    back within 1.5x from 5 s after too."""
    from fgddf_ros.engine import Measurement
    from fgddf_ros.runtime.robot import RobotRuntime
    from fgddf_ros.scenario.loader import load_scenario
    from fgddf_ros.sim.mocap import mocap_frames
    from fgddf_ros.sim.recording import Recording, simulate
    from fgddf_ros.sim.team import run_team
    env, d = ros_master
    fault, duration, seed = (3.0, 8.0), 16.0, 4
    raw = yaml.safe_load(open(HW))
    raw.setdefault("truth", {})["mocap_outliers"] = {"radius": 100.0, "prob": 1.0, "start": fault[0],
                                                     "duration": fault[1] - fault[0], "bodies": ["target3"],
                                                     "topic_prefix": "/vrpn_confused"}
    cfg = tmp_path / "hardware_2r5t_confused.yaml"
    cfg.write_text(yaml.safe_dump(raw))
    sc = load_scenario(str(cfg))
    start = math.ceil((time.time() + default_warmup(2)) / 0.1) * 0.1
    bag_path = os.path.join(d, "confused.bag")
    bodies = ["target%d" % i for i in range(1, 6)] + ["jackal1", "jackal2"]
    topics = " ".join("/robot%d/%s" % (i, t) for i in (1, 2) for t in ("estimate", "settings", "measurements",
                                                                       "estimate_local")) \
        + " /diagnostics " + " ".join("%s/%s/pose" % (p, b) for p in ("/vrpn_client_node", "/mocap_truth")
                                      for b in bodies)
    launch_xml = _team_launch(tmp_path / "confused.launch", cfg,
                              {"robot1": (cfg, {"vicon_prefix": "/vrpn_confused"}), "robot2": (cfg, {})}, start,
                              duration, seed, bag_path, topics)
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    rospy = rospy_node
    diags = []
    sub = rospy.Subscriber("/diagnostics", DiagnosticArray, diags.append, queue_size=200)
    garbage = rospy.Publisher("/vrpn_client_node/target4/pose", PoseStamped, queue_size=50)   # a foreign node (robot2 measures T4)
    launch = processes.roslaunch(launch_xml, {}, env, os.path.join(d, "confused.log"))
    n_garbage = 0
    try:
        def publish_garbage():
            nonlocal n_garbage
            if time.time() > start + 1.0 and n_garbage < 20:
                bad = PoseStamped()
                bad.header.stamp = rospy.Time.from_sec(time.time())
                bad.pose.position.x = float("nan")
                garbage.publish(bad)
                n_garbage += 1
        run_while_alive(launch, start + duration + 1.5, publish_garbage)
    finally:
        launch.stop()
        sub.unregister()
        garbage.unregister()
    bag = read_bag(bag_path)
    steps = int(round(duration / sc.dt))
    # the Vicon node's rejections are on /diagnostics, per reason
    vicon = [st for arr in diags for st in arr.status if status_key(st.name, st.hardware_id) == "fgddf_vicon/robot2"]
    assert vicon and int({kv.key: kv.value for kv in vicon[-1].values}.get("rejected/non_finite", -1)) == n_garbage, \
        (n_garbage, [(st.level, st.message, [(kv.key, kv.value) for kv in st.values]) for st in vicon[-3:]])
    assert any(st.level == 1 for st in vicon)
    frames = mocap_frames(sc, simulate(sc, seed, steps=steps + 1))
    assert frames.outlier["target3"].sum() >= 40 and not frames.outlier["target1"].any()
    # the reference's inputs: every measurement the Vicon nodes sent, the confusion taken out
    T3 = sc.variable("T3")
    meas = {r: [[] for _ in range(steps)] for r in sc.robots}
    for r in sc.robots:
        rt = RobotRuntime(sc, r, start_time=start)
        for m in bag.measurements[r]:
            k = int(math.ceil((m.stamp - start) / sc.dt - 1e-6))
            if not 1 <= k <= steps:
                continue
            value = np.array(m.value, dtype=float)
            if r == "robot1" and "T3" in m.variables and m.sensor == "biased_position":
                value = value - frames.published["target3"][k] + frames.truth["target3"][k]
            meas[r][k - 1].append(rt.measurement(m.sensor, m.variables, m.landmark, value, m.cov))
    ref = run_team(sc, Recording(sc, seed, {}, [None] * steps, meas), trust=True, rule="hs_cf",
                   nis=sc.integrity.nis, consistency=sc.integrity.consistency)
    pos = list(sc.specs[T3].position)

    def errors(robot):
        got, want = {}, {}
        for e in bag.estimates[robot]:
            if 1 <= e.step <= steps and e.mean is not None:
                got[e.step] = float(np.linalg.norm(e.mean[e.block("T3")][pos] - frames.truth["target3"][e.step]))
                want[e.step] = float(np.linalg.norm(ref.means[robot][T3][e.step - 1][pos]
                                                    - frames.truth["target3"][e.step]))
        return got, want

    def worst(series, t0, t1):
        vals = [v for k, v in series.items() if t0 <= k * sc.dt < t1]
        assert len(vals) >= 10 * (t1 - t0) - 5, (t0, t1, len(vals))
        return max(vals)
    figures = {}
    for robot in ("robot2", "robot1"):
        got, want = errors(robot)
        figures[robot] = (worst(got, *fault), worst(want, *fault), worst(got, fault[1] + 5.0, duration),
                          worst(want, fault[1] + 5.0, duration))
    print("mocap confusion (robot1's T3, 5 s): robot2 max error %.2f m (clean %.2f), from 5 s after %.2f (clean %.2f);"
          " robot1 %.2f (clean %.2f), from 5 s after %.2f (clean %.2f)" % (figures["robot2"] + figures["robot1"]))
    r2, r1 = figures["robot2"], figures["robot1"]
    assert r2[0] <= 3.0 * r2[1] and r2[2] <= 1.5 * r2[3], figures
    assert r1[2] <= 1.5 * r1[3], figures
