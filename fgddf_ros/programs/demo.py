"""``make demo``: the hardware experiment in simulation, on a real ROS 1 master.

Default (ROS): starts its own roscore on a free loopback port, launches the
motion-capture simulator and both robots (``launch/experiment.launch``) for about
20 s with HS-CF, records every topic to a bag, stops every process it started,
evaluates the bag (RMSE and NEES per robot and target against the simulated truth,
message and drop counts), prints a table and writes plots.

``--offline``: seeded Monte Carlo runs of the same scenario through the engine only
(centralized, isolated, HS-CF, HS-CI), no ROS needed.
"""
import argparse
import math
import os
import sys
import time

from .. import DEFAULT_SCENARIO
from ..analysis.runkey import RunKey
from ..sim.montecarlo import aggregate, run_once
from ..analysis.report import fmt, per_state_rows, progress, text_table
from ..scenario.loader import load_scenario


def offline(args):
    sc = load_scenario(args.config)
    rules = ["centralized", "isolated", "hs_cf", "hs_ci"]
    runs = [run_once(sc, seed, rules, success_prob=args.success_prob, conservative=args.conservative)
            for seed in progress(range(args.seed, args.seed + args.runs), args.runs, "runs")]
    summary = aggregate(sc, runs)
    print("fgddf_ros demo (offline engine run): scenario %s, %d runs x %d steps, success_prob %.2f, "
          "conservative filtering '%s'" % (sc.name, args.runs, sc.steps, args.success_prob,
                                           args.conservative or sc.conservative))
    print("position RMSE [m] per robot and state (targets: x, y; biases: b_x, b_y); NEES mean/dimension\n")
    header, rows = per_state_rows(sc, summary, [RunKey(r) for r in rules])
    print(text_table(header, rows))
    print()
    rows = []
    for rule in ("hs_cf", "hs_ci"):
        for robot in sc.robots:
            r = summary[RunKey(rule)]["robots"][robot]
            rows.append([rule, robot, fmt(r["lambda_mean"]), fmt(r["omega_mean"]),
                         fmt(r["floats_per_step"], "%.1f"), fmt(r["step_time_median"] * 1e6, "%.0f")])
    print(text_table(["rule", "robot", "mean lambda", "mean omega", "floats sent/step", "step [us]"], rows))
    return 0


def ros_demo(args):
    from ..ros import processes
    from ..analysis.evaluate import evaluate
    sc = load_scenario(args.config)
    out = os.path.abspath(args.out)
    os.makedirs(out, exist_ok=True)
    port = processes.free_port()
    env = processes.ros_env(port, os.path.join(out, "ros_home"))
    bag = os.path.abspath(args.bag) if args.bag else os.path.join(out, "demo_%s_p%g.bag" % (args.rule, args.success_prob))
    if os.path.exists(bag):
        os.remove(bag)
    print("fgddf_ros demo: private ROS master on 127.0.0.1:%d, rule %s, success_prob %.2f, %.0f s"
          % (port, args.rule, args.success_prob, args.duration))
    core = processes.start_roscore(port, env, out)
    launch = None
    try:
        start = math.ceil((time.time() + args.warmup) / sc.dt) * sc.dt
        launch = processes.roslaunch(os.path.join(processes.ROOT, "launch", "experiment.launch"), {
            "config": os.path.abspath(args.config), "rule": args.rule, "success_prob": args.success_prob,
            "seed": args.seed, "start_time": "%.3f" % start, "duration": args.duration, "bag": bag},
            env, os.path.join(out, "roslaunch.log"))
        end = start + args.duration + 1.5
        for _ in progress(range(int(math.ceil(end - time.time())) + 1), int(end - time.time()) + 1, "experiment"):
            if not launch.alive():
                raise RuntimeError("roslaunch exited early; see %s" % launch.log_path)
            time.sleep(max(0.0, min(1.0, end - time.time())))
    finally:
        if launch is not None:
            launch.stop()
        core.stop()
    if not os.path.exists(bag):
        raise RuntimeError("no bag was recorded (%s); see %s/roslaunch.log" % (bag, out))
    print("all processes stopped; bag %s (%.1f MB)\n" % (bag, os.path.getsize(bag) / 1e6))
    evaluate([bag], out)
    print("\nwrote %s/summary.json and %s/errors.png" % (out, out))
    return 0


def main(argv=None):
    p = argparse.ArgumentParser(prog="fgddf-demo", description=__doc__.split("\n")[0])
    p.add_argument("--config", default=DEFAULT_SCENARIO, help="scenario YAML (default: %(default)s)")
    p.add_argument("--offline", action="store_true", help="engine-only Monte Carlo, no ROS")
    p.add_argument("--rule", default="hs_cf", help="ROS demo: fusion rule (default %(default)s)")
    p.add_argument("--success-prob", type=float, default=1.0, help="message success probability")
    p.add_argument("--duration", type=float, default=20.0, help="ROS demo: experiment length [s]")
    p.add_argument("--warmup", type=float, default=5.0, help="ROS demo: seconds before step 0")
    p.add_argument("--out", default="out/demo", help="ROS demo: output directory")
    p.add_argument("--bag", default=None, help="ROS demo: bag path (default OUT/demo_RULE_pP.bag)")
    p.add_argument("--runs", type=int, default=20, help="offline: Monte Carlo runs (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="seed (default: %(default)s)")
    p.add_argument("--conservative", default=None, help="offline: none | uniform | conditional")
    args = p.parse_args(argv)
    if not 0.0 <= args.success_prob <= 1.0:
        p.error("--success-prob must be in [0, 1]")
    return offline(args) if args.offline else ros_demo(args)


if __name__ == "__main__":
    sys.exit(main())
