"""``make demo``: the hardware scenario offline through the engine (no ROS needed).

Runs seeded Monte Carlo runs of the 2-robot, 5-target hardware scenario and prints,
per robot and state, the position RMSE of the centralized estimator, isolated robots,
HS-CF and HS-CI, their ratios and the mean NEES; then lambda and omega.
"""
import argparse
import os
import sys

from .montecarlo import aggregate, run_once
from .report import fmt, per_state_rows, text_table
from .scenario import load_scenario

DEFAULT_CONFIG = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                              "config", "hardware_2r5t.yaml")


def progress(iterable, total, desc):
    """tqdm if available and on a terminal, else a plain iterator."""
    try:
        from tqdm import tqdm
        return tqdm(iterable, total=total, desc=desc, disable=not sys.stderr.isatty(), leave=False)
    except ImportError:  # pragma: no cover
        return iterable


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
    header, rows = per_state_rows(sc, summary, rules)
    print(text_table(header, rows))
    print()
    rows = []
    for rule in ("hs_cf", "hs_ci"):
        for robot in sc.robots:
            r = summary[rule]["robots"][robot]
            rows.append([rule, robot, fmt(r["lambda_mean"]), fmt(r["omega_mean"]),
                         fmt(r["floats_per_step"], "%.1f"), fmt(r["step_time_median"] * 1e6, "%.0f")])
    print(text_table(["rule", "robot", "mean lambda", "mean omega", "floats sent/step", "step [us]"], rows))
    return 0


def main(argv=None):
    p = argparse.ArgumentParser(prog="fgddf-demo", description=__doc__.split("\n")[0])
    p.add_argument("--config", default=DEFAULT_CONFIG, help="scenario YAML (default: %(default)s)")
    p.add_argument("--runs", type=int, default=20, help="Monte Carlo runs (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="first run seed (default: %(default)s)")
    p.add_argument("--success-prob", type=float, default=1.0, help="message success probability")
    p.add_argument("--conservative", default=None, help="none | uniform | conditional (default: scenario's)")
    args = p.parse_args(argv)
    return offline(args)


if __name__ == "__main__":
    sys.exit(main())
