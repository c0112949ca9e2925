"""``make bench``: speed figures (never asserted in tests).

``step`` (default): median and p95 wall time of one robot step of the hardware
scenario - predict, conservative filtering, measurement update, outgoing message,
delivery confirmation and fusion of the neighbour's message - for hs_cf, hs_ci and hs_ici,
next to the centralized filter's step. The public reference code took about 17 ms
per robot step on this kind of machine; the goal is <= 0.17 ms.

``ros``: a chain of 10 robots over a real ROS master at 10 Hz for 60 s on this machine: late
steps, CPU per fusion node, fusion latency (:mod:`fgddf_ros.programs.rosbench`).
"""
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # tiny matrices: threads only add overhead

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from .. import DEFAULT_SCENARIO as DEFAULT_CONFIG  # noqa: E402
from ..analysis.report import text_table  # noqa: E402
from ..sim.team import run_centralized, run_team  # noqa: E402
from ..scenario.loader import load_scenario  # noqa: E402
from ..sim.recording import simulate  # noqa: E402

REFERENCE_MS = 17.0


def bench_step(config, seeds, steps, conservative=None):
    sc = load_scenario(config)
    recs = [simulate(sc, s, steps=steps) for s in seeds]
    run_team(sc, recs[0], rule="hs_cf")              # warm-up (caches, imports)
    out = {}
    for rule in ("hs_cf", "hs_ci", "hs_ici"):
        t = np.concatenate([np.concatenate(list(run_team(sc, rec, rule=rule, conservative=conservative)
                                                 .step_time.values())) for rec in recs])
        out[rule] = t
    out["centralized"] = np.concatenate([run_centralized(sc, rec).step_time["centralized"] for rec in recs])
    return sc, out


def main(argv=None):
    p = argparse.ArgumentParser(prog="fgddf-bench", description=__doc__.split("\n")[0])
    p.add_argument("what", nargs="?", default="all", choices=["step", "montecarlo", "scaling", "ros", "all"],
                   help="step: one robot step; montecarlo: 50 runs x 200 steps x 3 rules on sim_10r12t; "
                        "scaling: chains of 10-100 robots; ros: a chain of --ros-robots over ROS; all (default)")
    p.add_argument("--ros-robots", type=int, default=10, help="ros: robots on the chain (default %(default)s)")
    p.add_argument("--ros-duration", type=float, default=60.0, help="ros: seconds of steps (default %(default)s)")
    p.add_argument("--config", default=DEFAULT_CONFIG)
    p.add_argument("--runs", type=int, default=5, help="seeded runs (default %(default)s)")
    p.add_argument("--steps", type=int, default=400, help="steps per run (default %(default)s)")
    p.add_argument("--conservative", default=None)
    p.add_argument("--json", default=None, help="also write the figures to this JSON file")
    a = p.parse_args(argv)
    if a.what in ("step", "all"):
        step_bench(a)
    if a.what in ("montecarlo", "all"):
        cfg = os.path.join(os.path.dirname(DEFAULT_CONFIG), "sim_10r12t.yaml")
        print("\n== Monte Carlo speed: 50 runs x 200 steps x 3 rules on sim_10r12t, all cores (goal <= 60 s)")
        t0 = time.time()
        fgddf("montecarlo", cfg, "--runs", "50", "--rules", "centralized,hs_cf,hs_ci", "--success-prob", "1.0",
              "--out", "out/bench_montecarlo")
        print("Monte Carlo wall time: %.1f s" % (time.time() - t0))
    if a.what in ("scaling", "all"):
        print("\n== Scaling: per-robot step time for chains of 10, 20, 50, 100 robots (goal growth <= 1.2x)")
        fgddf("scaling", "--sizes", "10,20,50,100", "--steps", "60", "--out", "out/bench_scaling")
    if a.what in ("ros", "all"):
        from .rosbench import ros_chain_bench
        res = ros_chain_bench(a.ros_robots, a.ros_duration, os.path.abspath("out/bench_ros"))
        if a.json:
            with open(os.path.splitext(a.json)[0] + "_ros.json", "w") as f:
                json.dump(res, f, indent=2, sort_keys=True)
    return 0


def fgddf(*args):
    """Run the ``fgddf`` command as a user does (a process, not an import of the cli)."""
    subprocess.run([sys.executable, "-m", "fgddf_ros.programs.cli"] + list(args), check=True)


def step_bench(a):
    t0 = time.time()
    sc, out = bench_step(a.config, range(a.runs), a.steps, a.conservative)
    rows, res = [], {}
    for name, t in out.items():
        med, p95 = np.median(t) * 1e3, np.percentile(t, 95) * 1e3
        res[name] = {"median_ms": med, "p95_ms": p95, "samples": int(t.size)}
        rows.append([name, "%.3f" % med, "%.3f" % p95, "%.0fx" % (REFERENCE_MS / med), str(t.size)])
    print("fgddf_ros bench: one robot step, scenario %s (%d runs x %d steps), conservative '%s'"
          % (sc.name, a.runs, a.steps, a.conservative or sc.conservative))
    print("machine: %s, %d cores, Python %s, numpy %s" % (platform.processor() or platform.machine(),
                                                          os.cpu_count(), platform.python_version(),
                                                          np.__version__))
    print(text_table(["rule", "median [ms]", "p95 [ms]", "vs reference 17 ms", "samples"], rows))
    print("(centralized = one step of the global 24-state filter with both robots' measurements)")
    print("goal: median <= 0.170 ms per robot step; wall time of the benchmark %.1f s" % (time.time() - t0))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(res, f, indent=2)


if __name__ == "__main__":
    sys.exit(main())
