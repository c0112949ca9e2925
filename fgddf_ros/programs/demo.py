"""``make demo``: the hardware experiment in simulation, on a real ROS 1 master.

Default (ROS): :mod:`fgddf_ros.programs.experiment` (``fgddf experiment``) on the default
scenario: starts its own roscore on a free loopback port, launches the motion-capture
simulator and every robot of the scenario (``--config``; a launch file written per scenario,
the same structure as ``launch/experiment.launch``) for about 20 s with the scenario's rule,
records what evaluation and replay need to a bag, stops every process it started, evaluates the bag (RMSE and NEES per robot and
target against the simulated truth, the centralized filter on the recorded measurements,
message and drop counts), prints tables and writes plots.

``--offline``: seeded Monte Carlo runs of the same scenario through the engine only
(centralized, isolated, HS-CF, HS-CI), no ROS needed.
"""
import argparse
import sys

from .. import DEFAULT_SCENARIO
from . import experiment
from ..engine.errors import FgddfError
from ..analysis.runkey import RunKey
from ..sim.montecarlo import aggregate, run_once
from ..analysis.report import fmt, per_state_rows, progress, text_table
from ..scenario.loader import load_scenario
from ..scenario.spec import ProbabilityError, probability


def offline(args):
    sc = load_scenario(args.config)
    rules = ["centralized", "isolated", "hs_ci"] + (["hs_cf"] if sc.is_tree() else [])
    success_prob = sc.network.success_prob if args.success_prob is None else args.success_prob
    runs = [run_once(sc, seed, rules, success_prob=success_prob, conservative=args.conservative)
            for seed in progress(range(args.seed, args.seed + args.runs), args.runs, "runs")]
    summary = aggregate(sc, runs)
    print("fgddf_ros demo (offline engine run): scenario %s, %d runs x %d steps, success_prob %.2f, "
          "conservative filtering '%s'" % (sc.name, args.runs, sc.steps, success_prob,
                                           args.conservative or sc.conservative))
    print("position RMSE [m] per robot and state (targets: x, y; biases: b_x, b_y); NEES mean/dimension\n")
    header, rows = per_state_rows(sc, summary, [RunKey(r) for r in rules])
    print(text_table(header, rows))
    print()
    rows = []
    for rule in (r for r in ("hs_cf", "hs_ci") if r in rules):
        for robot in sc.robots:
            r = summary[RunKey(rule)]["robots"][robot]
            rows.append([rule, robot, fmt(r["lambda_mean"]), fmt(r["omega_mean"]),
                         fmt(r["floats_per_step"], "%.1f"), fmt(r["step_time_median"] * 1e6, "%.0f")])
    print(text_table(["rule", "robot", "mean lambda", "mean omega", "floats sent/step", "step [us]"], rows))
    return 0


def main(argv=None):
    p = argparse.ArgumentParser(prog="fgddf-demo", description=__doc__.split("\n")[0])
    experiment.add_arguments(p, default_config=DEFAULT_SCENARIO)
    p.add_argument("--offline", action="store_true", help="engine-only Monte Carlo, no ROS")
    p.add_argument("--out", default="out/demo", help="ROS demo: output directory")
    p.add_argument("--runs", type=int, default=20, help="offline: Monte Carlo runs (default: %(default)s)")
    p.add_argument("--conservative", default=None, help="none | uniform | conditional (default: the scenario's)")
    args = p.parse_args(argv)
    if args.success_prob is not None:
        try:
            probability(args.success_prob, "--success-prob")
        except ProbabilityError as e:
            p.error(str(e))
    if args.offline:   # the ROS demo's options would be ignored: say so instead
        ros_only = [opt for opt in ("rule", "duration", "warmup", "bag", "clock_offsets", "rviz", "launch_only", "out")
                    if getattr(args, opt) != p.get_default(opt)]
        if ros_only:
            p.error("--offline runs centralized, isolated, hs_ci and hs_cf through the engine and writes no files; "
                    "%s appl%s to the ROS demo only" % (", ".join("--" + o.replace("_", "-") for o in ros_only),
                                                          "ies" if len(ros_only) == 1 else "y"))
    try:
        return offline(args) if args.offline else experiment.run_and_evaluate(args)
    except FgddfError as e:
        print("fgddf-demo: error: %s" % e, file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
