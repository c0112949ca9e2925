"""``fgddf run-bag MOCAP.bag --config C --rule R [--bodies NAME=BODY,...]``: the team on a recorded
motion-capture bag, on the bag's clock, then the evaluation against the bag's motion capture.

Like ``fgddf experiment`` (:mod:`fgddf_ros.programs.experiment`), on one machine and a private
roscore on a free loopback port, with the poses of a recorded vrpn_client_ros bag
(``<prefix>/<body>/pose``) instead of the motion-capture simulator:

1. the robots (the scenario's generated launch file without the simulator) on sim time, step 0 at
   the bag's first stamp; waited for until every fusion node listens to its measurements and
   every Vicon node to its poses;
2. ``rosbag record`` of :func:`~fgddf_ros.ros.launchgen.record_topics` by name, before the clock
   starts (on sim time a pattern subscribes only once the clock runs and loses the first steps);
   waited for until it subscribed to every topic;
3. ``rosbag play --clock`` of exactly the pose topics the Vicon nodes subscribe to (renamed to
   the scenario's bodies, ``--bodies``);
4. when the bag has played: the robots stopped first (their last step is published at SIGINT),
   then the recorder;
5. :func:`~fgddf_ros.analysis.evaluate.evaluate` of the recorded bag with the bag's motion
   capture as the truth.

A node that dies, or a process that ends early, ends the command at once with its last error
lines (:func:`fgddf_ros.programs.experiment.watch`).

Motion-capture bodies. The scenario names every body the team uses: a target's in
``vicon.bodies`` (``T3: target3``), a robot's own in ``robots.<R>.vicon_body`` (the Vicon node's
bias measurements ``m = s + v`` come from it). ``--bodies`` renames them for one bag: each
``NAME=BODY`` maps a scenario name (the target's variable ``T3``, the robot ``robot1``, or the
scenario's body name ``target3``/``jackal1``) to the body in the bag. A body that the team
subscribes to and that the bag lacks is an error that names it.
"""
import os
import time
import xmlrpc.client

from ..engine import Kind
from ..engine.errors import FgddfError
from ..scenario.loader import load_scenario
from ..scenario.spec import probability
from . import experiment


class RunBagError(FgddfError, ValueError):
    """An option of ``fgddf run-bag`` or its bag is unusable (the message names the option or body)."""


#: seconds to wait for the nodes and the recorder to subscribe before the clock starts
CONNECT_TIMEOUT = 60.0


def team_bodies(sc):
    """The motion-capture bodies the team's Vicon nodes subscribe to, in the scenario's names.

    Returns
    -------
    dict
        ``{body: (name, [robots])}``: ``name`` is the target's variable or the robot whose own
        body it is; ``robots`` those whose Vicon node subscribes to it.
    """
    out = {}

    def add(body, name, robot):
        robots = out.setdefault(body, (name, []))[1]
        if robot not in robots:
            robots.append(robot)

    for rname, rb in sc.robots.items():
        for sensor in rb.sensors:
            if sensor.kind in ("biased_position", "range_bearing_target"):
                m = sensor.models[0]
                t = m.variables[0] if sensor.kind == "biased_position" else m.target
                add(sc.vicon.bodies[t], t.name, rname)
            if sensor.kind in ("bias", "range_bearing_landmarks", "range_bearing_target") and rb.vicon_body:
                add(rb.vicon_body, rname, rname)
    return out


def parse_bodies(text, sc):
    """``"T1=Target01,robot1=Jackal_A"`` -> ``{scenario body: bag body}`` for every body of the team.

    A key is a target variable, a robot, or a body name of the scenario (``vicon.bodies``,
    ``robots.<R>.vicon_body``); bodies not given keep their scenario name.
    """
    names = {}   # every accepted key -> the scenario's body name
    for v in sc.global_variables:
        if v.kind is Kind.TARGET and v in sc.vicon.bodies:
            names[v.name] = names[sc.vicon.bodies[v]] = sc.vicon.bodies[v]
    for rname, rb in sc.robots.items():
        if rb.vicon_body:
            names[rname] = names[rb.vicon_body] = rb.vicon_body
    out = {}
    for part in filter(None, (p.strip() for p in (text or "").split(","))):
        key, sep, body = (x.strip() for x in part.partition("="))
        if not sep or not key or not body:
            raise RunBagError("--bodies: expected NAME=BODY, got %r" % part)
        if key not in names:
            raise RunBagError("--bodies: %r is not a target, robot or body of scenario %s (known: %s)"
                              % (key, sc.name, ", ".join(sorted(names))))
        if names[key] in out and out[names[key]] != body:
            raise RunBagError("--bodies: body %s given twice (%s and %s)" % (names[key], out[names[key]], body))
        out[names[key]] = body
    return {b: out.get(b, b) for b in sorted(set(names.values()))}


def playback(sc, mapping, bag_topics, bag_name="the bag"):
    """The topics to play and their renaming: ``[(bag topic, scenario topic)]`` for every body the
    team subscribes to; :class:`RunBagError` naming each body that the bag lacks."""
    prefix = sc.vicon.topic_prefix.rstrip("/")
    out, missing = [], []
    for body, (name, robots) in sorted(team_bodies(sc).items()):
        src = "%s/%s/pose" % (prefix, mapping.get(body, body))
        if src not in bag_topics:
            what = ("%s's own body, for its %s measurements" % (
                        name, "bias" if any(x.kind == "bias" for x in sc.robots[name].sensors) else "range-bearing")
                    if name in sc.robots else
                    "target %s, measured by %s" % (name, ", ".join(robots)))
            how = ("given by --bodies" if mapping.get(body, body) != body else
                   "--bodies %s=BODY names it in the bag" % name)
            missing.append("'%s' (%s; %s)" % (mapping.get(body, body), what, how))
        out.append((src, "%s/%s/pose" % (prefix, body)))
    if missing:
        poses = sorted(t for t in bag_topics if t.endswith("/pose"))
        raise RunBagError("%s has no pose of body %s; its pose topics: %s"
                          % (bag_name, ", ".join(missing), ", ".join(poses) or "none"))
    return out


def renamed_truth(truth, mapping):
    """The bag's motion capture under the scenario's body names (``mapping``: scenario -> bag)."""
    from ..analysis.truth import Truth
    series = dict(truth.series)
    for body, in_bag in mapping.items():
        if in_bag != body and in_bag in truth.series:
            series[body] = truth.series[in_bag]
    return Truth(series, truth.source)


def _subscribers(uri):
    code, msg, state = xmlrpc.client.ServerProxy(uri).getSystemState("/fgddf_run_bag")
    if code != 1:
        raise RuntimeError("ROS master at %s: getSystemState failed: %s" % (uri, msg))
    return {t: set(nodes) for t, nodes in state[1]}


def wait_subscribed(uri, wanted, managed, timeout=CONNECT_TIMEOUT):
    """Until every ``(topic, node)`` of ``wanted`` is subscribed (``node`` a name or a prefix ending
    in ``*``), watching ``managed``; :class:`~fgddf_ros.ros.processes.NodeDied` or a timeout."""
    t_end = time.time() + timeout
    while True:
        subs = _subscribers(uri)
        left = [(t, n) for t, n in wanted if not any(s == n or (n.endswith("*") and s.startswith(n[:-1]))
                                                     for s in subs.get(t, ()))]
        if not left:
            return
        if time.time() > t_end:
            raise RuntimeError("after %.0f s still not subscribed: %s" % (timeout, ", ".join(
                "%s by %s" % tn for tn in left[:5])))
        experiment.watch(managed, time.time() + 0.2)


def run(mocap, config, out, rule=None, success_prob=None, seed=0, bodies=None, bag=None, conservative=None):
    """Run the team of ``config`` on the recorded motion capture ``mocap``; returns
    ``(recorded bag, truth)`` (see the module docstring)."""
    from ..analysis.bagio import read_bag
    from ..analysis.truth import from_bag_data
    from ..ros import processes
    from ..ros.launchgen import record_topics
    sc = load_scenario(config)
    mapping = parse_bodies(bodies, sc)
    mocap = os.path.abspath(mocap)
    data = read_bag(mocap, require_estimates=False, require_fgddf=False)
    plays = playback(sc, mapping, data.topics, "bag %s" % os.path.basename(mocap))
    truth = renamed_truth(from_bag_data(data), mapping)
    starts = [t[0] for t, _ in data.mocap.values() if len(t)]
    if not starts:
        raise RunBagError("bag %s has no motion-capture poses" % mocap)
    t0, t1 = min(starts), max(t[-1] for t, _ in data.mocap.values() if len(t))
    out = os.path.abspath(out)
    os.makedirs(out, exist_ok=True)
    rule = rule or sc.rule
    success_prob = sc.network.success_prob if success_prob is None else success_prob
    bag = os.path.abspath(bag) if bag else os.path.join(out, "%s_%s_p%g.bag" % (sc.name, rule, success_prob))
    if os.path.exists(bag):
        os.remove(bag)
    topics = record_topics(sc)
    launch_file = experiment.write_launch(sc, config, out, topics=topics)
    port = processes.free_port()
    env = processes.ros_env(port, os.path.join(out, "ros_home"))
    uri = env["ROS_MASTER_URI"]
    print("fgddf_ros run-bag %s: scenario %s, %d robots (%s) on the bag's clock (%.1f s, step 0 at %.3f), "
          "private ROS master on 127.0.0.1:%d, rule %s, success_prob %.2f; playing %s"
          % (os.path.basename(mocap), sc.name, len(sc.robots), ", ".join(sc.robots), t1 - t0, t0, port, rule,
             success_prob, ", ".join(s if s == d else "%s as %s" % (s, d) for s, d in plays)))
    core = processes.start_roscore(port, env, out)
    launch = record = play = None
    try:
        args = {"rule": rule, "success_prob": success_prob, "seed": seed, "start_time": "%.3f" % t0,
                "record": "false", "mocap_sim": "false", "use_sim_time": "true"}
        if conservative:
            args["conservative"] = conservative
        launch = processes.roslaunch(launch_file, args, env, os.path.join(out, "roslaunch.log"))
        wanted = [("/%s/measurements" % r, "/%s/fusion" % r) for r in sc.robots]
        for body, (_, robots) in team_bodies(sc).items():
            wanted += [("%s/%s/pose" % (sc.vicon.topic_prefix.rstrip("/"), body), "/%s/vicon" % r) for r in robots]
        wait_subscribed(uri, wanted, [launch])
        record = processes.Managed(["rosbag", "record", "--lz4", "-O", bag] + topics, env,
                                   os.path.join(out, "record.log"))
        wait_subscribed(uri, [(t, "/record_*") for t in topics], [launch, record])
        cmd = ["rosbag", "play", "--clock", "-q", "--wait-for-subscribers", mocap]
        cmd += ["%s:=%s" % (s, d) for s, d in plays if s != d] + ["--topics"] + [s for s, _ in plays]
        play = processes.Managed(cmd, env, os.path.join(out, "play.log"))
        t_end = time.time() + (t1 - t0) + CONNECT_TIMEOUT
        while play.alive():
            if time.time() > t_end:
                raise RuntimeError("rosbag play of %.1f s did not end within %.0f s; see %s"
                                   % (t1 - t0, t_end - t0, play.log_path))
            experiment.watch([launch, record], time.time() + 0.2)
        if play.proc.returncode != 0:
            play.check("rosbag play")
        launch.check()
        launch.stop()   # the robots first: their last step goes out at SIGINT, to the recorder
        launch = None
        record.stop()
        record = None
    finally:
        for m in (play, launch, record):
            if m is not None:
                m.stop()
        core.stop()
    if not os.path.exists(bag):
        raise RuntimeError("no bag was recorded (%s); see %s/record.log" % (bag, out))
    print("all processes stopped; bag %s (%.1f MB)\n" % (bag, os.path.getsize(bag) / 1e6))
    return bag, truth


def print_arguments(a):
    """``--print record``: the topics to record, by name; ``--print play``: the renaming and the
    topics of ``rosbag play`` (for the README's procedure with robots on several machines)."""
    from ..analysis.bagio import read_bag
    from ..ros.launchgen import record_topics
    sc = load_scenario(a.config)
    mapping = parse_bodies(a.bodies, sc)
    data = read_bag(a.mocap, require_estimates=False, require_fgddf=False)
    plays = playback(sc, mapping, data.topics, "bag %s" % os.path.basename(a.mocap))
    if a.print == "record":
        print(" ".join(record_topics(sc)))
    else:   # remappings first: rosbag play's --topics takes every argument after it
        print(" ".join(["%s:=%s" % (s, d) for s, d in plays if s != d] + ["--topics"] + [s for s, _ in plays]))
    return 0


def run_and_evaluate(a):
    """The ``fgddf run-bag`` command on parsed arguments."""
    from ..analysis.evaluate import evaluate
    if a.success_prob is not None:
        probability(a.success_prob, "--success-prob")
    if not os.path.exists(a.mocap):
        raise RunBagError("bag %s does not exist" % a.mocap)
    if a.print:
        return print_arguments(a)
    bag, truth = run(a.mocap, a.config, a.out, rule=a.rule, success_prob=a.success_prob, seed=a.seed,
                     bodies=a.bodies, bag=a.bag, conservative=a.conservative)
    _, written = evaluate([bag], a.out, truth=truth)
    print("\nwrote %s/{%s}" % (a.out, ", ".join(written)))
    return 0


def add_arguments(p):
    """The options of ``fgddf run-bag``."""
    p.add_argument("mocap", metavar="MOCAP.bag", help="recorded vrpn_client_ros bag (<prefix>/<body>/pose)")
    p.add_argument("--config", required=True, help="scenario YAML")
    p.add_argument("--rule", default=None, help="fusion rule (default: the scenario's fusion.rule)")
    p.add_argument("--bodies", default=None, metavar="NAME=BODY,...",
                   help="the bag's body of a target (T3=...), a robot (robot1=...) or a scenario body "
                        "(target3=...); default: the scenario's vicon.bodies and robots.<R>.vicon_body")
    p.add_argument("--success-prob", type=float, default=None,
                   help="message success probability (default: the scenario's network.success_prob)")
    p.add_argument("--seed", type=int, default=0, help="seed of drops and measurement noise (default 0)")
    p.add_argument("--conservative", default=None, choices=["none", "uniform", "conditional"])
    p.add_argument("--bag", default=None, help="recorded bag (default OUT/SCENARIO_RULE_pP.bag)")
    p.add_argument("--out", default="out/run_bag", help="output directory (default %(default)s)")
    p.add_argument("--print", default=None, choices=["record", "play"],
                   help="run nothing: print the topics to record (record) or the arguments of rosbag play "
                        "after the bag (play), for running the robots on their own machines (README)")
    return p
