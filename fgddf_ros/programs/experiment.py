"""``fgddf experiment CONFIG``: a whole team over ROS for any scenario, then its evaluation.

Writes the scenario's launch file (:mod:`fgddf_ros.ros.launchgen`: motion-capture simulator,
one ``robot.launch`` per robot, recorder) into the output directory, starts a private roscore
on a free loopback port, runs the launch for ``--duration`` s from a common start time,
stops every process it started and evaluates the bag (truth, link counts, the centralized
filter on the recorded measurements). ``make demo`` is this on the default scenario.
``--launch-only`` writes the launch file and prints the ``roslaunch`` line, for a master that
runs elsewhere.
"""
import math
import os
import sys
import time

from ..analysis.report import progress
from ..engine.errors import FgddfError
from ..scenario.loader import load_scenario
from ..scenario.spec import probability

class ExperimentArgumentError(FgddfError, ValueError):
    """An experiment option is invalid (the message names it)."""


#: seconds before step 0, by team size: every node must be up before the first step, or it
#: joins at a later grid step (measured on a 2-core machine: about 1.3 s per robot's two nodes)
WARMUP_BASE, WARMUP_PER_ROBOT = 3.0, 2.5   # 2.5 s: a 2-core machine starts 9 Python nodes in ~9 s


def default_warmup(n_robots):
    """Seconds between launching and step 0 for a team of ``n_robots``."""
    return WARMUP_BASE + WARMUP_PER_ROBOT * n_robots


def parse_offsets(text, sc):
    """``"robot1=0.05,robot2=-0.05"`` -> ``{robot: seconds}`` (names checked against the scenario)."""
    out = {}
    for part in filter(None, (p.strip() for p in (text or "").split(","))):
        name, sep, val = part.partition("=")
        if not sep:
            raise ExperimentArgumentError("--clock-offsets: expected ROBOT=SECONDS, got %r" % part)
        if name not in sc.robots:
            raise ExperimentArgumentError("--clock-offsets: %r is not a robot of %s (robots: %s)"
                             % (name, sc.name, ", ".join(sc.robots)))
        try:
            out[name] = float(val)
        except ValueError:
            raise ExperimentArgumentError("--clock-offsets: %s=%r is not a number of seconds" % (name, val))
    return out


def write_launch(sc, config, out, clock_offsets=None, topics=None):
    """The scenario's launch file in ``out`` (and its rviz configuration ``team_<scenario>.rviz``,
    passed as ``rviz_config`` when the launch runs with ``rviz:=true``); returns its path."""
    from ..ros.launchgen import write_experiment_launch
    from ..ros.rvizgen import write_team_rviz
    write_team_rviz(sc, os.path.join(out, "team_%s.rviz" % sc.name))
    return write_experiment_launch(sc, os.path.abspath(config), os.path.join(out, "experiment_%s.launch" % sc.name),
                                   clock_offsets, topics)


#: seconds between two looks at the started processes (a node that dies ends the command this soon)
WATCH_PERIOD = 0.2


def watch(managed, until):
    """Sleep until the wall time ``until``, looking every :data:`WATCH_PERIOD` s whether a process
    of ``managed`` (:class:`~fgddf_ros.ros.processes.Managed`) ended or a node it launched died;
    then raises :class:`~fgddf_ros.ros.processes.NodeDied` naming it, with its last error lines."""
    from ..ros.processes import NodeDied
    while True:
        for m in managed:
            try:
                m.check()
            except NodeDied as e:   # say so now: stopping the others takes a few seconds
                print("\nfgddf: %s; stopping every process started" % str(e).split(";")[0], file=sys.stderr)
                raise
        left = until - time.time()
        if left <= 0:
            return
        time.sleep(min(WATCH_PERIOD, left))


def run(config, out, rule=None, success_prob=None, duration=20.0, warmup=None, seed=0, bag=None,
        clock_offsets=None, conservative=None, topics=None, on_tick=None, rviz=False, during=None):
    """Run the experiment of ``config`` over ROS; returns the bag path (see the module docstring).

    ``rule``, ``success_prob``, ``conservative``: None for the scenario's own.

    ``topics``: what to record (default: :func:`~fgddf_ros.ros.launchgen.record_topics`);
    ``on_tick(out, start, end)``: called about once a second while the launch runs (the bench reads
    the nodes' CPU times through it); ``during(env, start)``: called once, right after the launch
    started, with the private master's environment and the start time (a test adds its own process
    to the team's master this way)."""
    from ..ros import processes
    sc = load_scenario(config)
    out = os.path.abspath(out)
    os.makedirs(out, exist_ok=True)
    launch_file = write_launch(sc, config, out, clock_offsets, topics)
    warmup = default_warmup(len(sc.robots)) if warmup is None else warmup
    rule = rule or sc.rule
    success_prob = sc.network.success_prob if success_prob is None else success_prob
    port = processes.free_port()
    env = processes.ros_env(port, os.path.join(out, "ros_home"))
    bag = os.path.abspath(bag) if bag else os.path.join(out, "%s_%s_p%g.bag" % (sc.name, rule, success_prob))
    if os.path.exists(bag):
        os.remove(bag)
    print("fgddf_ros experiment %s: %d robots (%s), private ROS master on 127.0.0.1:%d, rule %s, "
          "success_prob %.2f, %.0f s after %.0f s of start-up; launch file %s"
          % (sc.name, len(sc.robots), ", ".join(sc.robots), port, rule, success_prob, duration, warmup, launch_file))
    core = processes.start_roscore(port, env, out)
    launch = None
    try:
        start = math.ceil((time.time() + warmup) / sc.dt) * sc.dt
        args = {"rule": rule, "success_prob": success_prob, "seed": seed, "start_time": "%.3f" % start,
                "duration": duration, "bag": bag}
        if conservative:
            args["conservative"] = conservative
        if rviz:   # the operator's view (needs a display)
            args.update(rviz="true", rviz_config=os.path.join(out, "team_%s.rviz" % sc.name))
        launch = processes.roslaunch(launch_file, args, env, os.path.join(out, "roslaunch.log"))
        if during is not None:
            during(env, start)
        end = start + duration + 1.5
        total = int(math.ceil(end - time.time())) + 1
        for _ in progress(range(total), total, "experiment"):
            if on_tick is not None:
                on_tick(out, start, end)
            watch([launch], min(time.time() + 1.0, end))
    finally:
        if launch is not None:
            launch.stop()
        core.stop()
    if not os.path.exists(bag):
        raise RuntimeError("no bag was recorded (%s); see %s/roslaunch.log" % (bag, out))
    print("all processes stopped; bag %s (%.1f MB)\n" % (bag, os.path.getsize(bag) / 1e6))
    return bag


def run_and_evaluate(a):
    """The ``fgddf experiment`` / ``make demo`` command on parsed arguments."""
    from ..analysis.evaluate import evaluate
    if a.success_prob is not None:
        probability(a.success_prob, "--success-prob")
    sc = load_scenario(a.config)
    offsets = parse_offsets(getattr(a, "clock_offsets", None), sc)
    if getattr(a, "launch_only", False):
        os.makedirs(a.out, exist_ok=True)
        path = write_launch(sc, a.config, a.out, offsets)
        print("wrote %s\nrun it on a master with:\n  roslaunch %s start_time:=T bag:=/path/run.bag "
              "[rule:=hs_ci success_prob:=0.5 ...]\n(T: the ROS time of step 0, a multiple of dt = %g s a few "
              "seconds ahead; see docs/ros.md)" % (path, path, sc.dt))
        return 0
    duration = sc.steps * sc.dt if a.duration is None else a.duration
    if not duration > 0:
        raise ExperimentArgumentError("--duration: %r s; expected a positive number of seconds" % (a.duration,))
    bag = run(a.config, a.out, rule=a.rule, success_prob=a.success_prob, duration=duration, warmup=a.warmup,
              seed=a.seed, bag=a.bag, clock_offsets=offsets, conservative=getattr(a, "conservative", None),
              rviz=getattr(a, "rviz", False))
    _, written = evaluate([bag], a.out)
    print("\nwrote %s/{%s}" % (a.out, ", ".join(written)))
    return 0


def add_arguments(p, default_config=None):
    """The experiment's options (shared by ``fgddf experiment`` and ``make demo``)."""
    if default_config is None:
        p.add_argument("config", help="scenario YAML")
    else:
        p.add_argument("--config", default=default_config, help="scenario YAML (default: %(default)s)")
    p.add_argument("--rule", default=None, help="fusion rule (default: the scenario's fusion.rule)")
    p.add_argument("--success-prob", type=float, default=None,
                   help="message success probability (default: the scenario's network.success_prob)")
    p.add_argument("--duration", type=float, default=None,
                   help="experiment length [s] (default: the scenario's steps x dt, 20 s for the shipped 200-step "
                        "scenarios)")
    p.add_argument("--warmup", type=float, default=None,
                   help="seconds before step 0 (default %g + %g per robot)" % (WARMUP_BASE, WARMUP_PER_ROBOT))
    p.add_argument("--seed", type=int, default=0, help="seed of drops and synthetic noise (default 0)")
    p.add_argument("--bag", default=None, help="bag path (default OUT/SCENARIO_RULE_pP.bag)")
    p.add_argument("--clock-offsets", default=None, metavar="R=S,...",
                   help="per-robot clock offsets [s], e.g. robot1=0.05,robot2=-0.05 (default none)")
    p.add_argument("--rviz", action="store_true", help="also show the team in rviz (needs a display)")
    p.add_argument("--launch-only", action="store_true",
                   help="write the launch file into OUT and print the roslaunch line; run nothing")
    return p

