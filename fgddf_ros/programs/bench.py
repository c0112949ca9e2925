"""``make bench``: speed figures (never asserted in tests).

``step`` (default): median and p95 wall time of one robot step of the hardware
scenario - predict, conservative filtering, measurement update, outgoing message,
delivery confirmation and fusion of the neighbour's message - for hs_cf, hs_ci and hs_ici,
next to the centralized filter's step. The public reference code took about 17 ms
per robot step on this kind of machine; the goal is <= 0.17 ms.

``trust``: the CPU per fusion message of the trust checks (:mod:`fgddf_ros.programs.trustbench`).

``ros``: a chain of 10 robots over a real ROS master at 10 Hz for 60 s on this machine: late
steps, CPU per fusion node, fusion latency (:mod:`fgddf_ros.programs.rosbench`).

``--against REV``: this tree against revision ``REV`` in one run. ``REV`` is checked out into a
temporary git worktree; the step figures (:mod:`fgddf_ros.programs.benchprobe`) and the Monte
Carlo study (each tree's own ``fgddf montecarlo``) run for both trees, alternating (ABBA over
``--rounds``), each in a subprocess whose ``PYTHONPATH`` is its tree, so the two revisions never
share an interpreter. Printed: the ratios this tree / REV of the Monte Carlo CPU time (user +
system of the study's whole process tree, from ``resource.getrusage(RUSAGE_CHILDREN)``), of the
HS-CF robot step, and of the step against the centralized step.
"""
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # tiny matrices: threads only add overhead

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import resource  # noqa: E402
import shutil  # noqa: E402
import signal  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from .. import DEFAULT_SCENARIO as DEFAULT_CONFIG  # noqa: E402
from ..analysis.report import text_table  # noqa: E402
from ..sim.team import run_centralized, run_team  # noqa: E402
from ..scenario.loader import load_scenario  # noqa: E402
from ..sim.recording import simulate  # noqa: E402
from . import benchprobe  # noqa: E402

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
    p.add_argument("what", nargs="?", default="all", choices=["step", "montecarlo", "scaling", "ros", "nonlinear", "trust",
                                                         "all"],
                   help="step: one robot step; montecarlo: 50 runs x 200 steps x 3 rules on sim_10r12t; "
                        "scaling: chains of 10-100 robots; ros: a chain of --ros-robots over ROS; nonlinear: the paper's "
                        "nonlinear study (sim_5r6t, --nonlinear-rules) over ROS for its length against the offline "
                        "Monte Carlo; trust: the CPU per message of the trust checks (trustbench.py); all (default)")
    p.add_argument("--ros-robots", type=int, default=10, help="ros: robots on the chain (default %(default)s)")
    p.add_argument("--ros-duration", type=float, default=60.0, help="ros: seconds of steps (default %(default)s)")
    p.add_argument("--nonlinear-config", default=os.path.join(os.path.dirname(DEFAULT_CONFIG), "sim_5r6t.yaml"),
                   help="nonlinear: scenario (default %(default)s)")
    p.add_argument("--nonlinear-rules", default="hs_cf,hs_ci", help="nonlinear: rules (default %(default)s)")
    p.add_argument("--nonlinear-seeds", default="0,1,2", help="nonlinear: seeds of the ROS runs per rule "
                                                              "(default %(default)s)")
    p.add_argument("--config", default=DEFAULT_CONFIG)
    p.add_argument("--runs", type=int, default=5, help="seeded runs (default %(default)s)")
    p.add_argument("--steps", type=int, default=400, help="steps per run (default %(default)s)")
    p.add_argument("--conservative", default=None)
    p.add_argument("--json", default=None, help="also write the figures to this JSON file")
    p.add_argument("--against", default=None, metavar="REV",
                   help="compare this tree with git revision REV in one run (step and montecarlo only)")
    p.add_argument("--rounds", type=int, default=2,
                   help="--against: rounds of alternating runs, ABBA order (default %(default)s)")
    p.add_argument("--mc-runs", type=int, default=50,
                   help="--against: Monte Carlo runs per study (default %(default)s, as the plain bench)")
    a = p.parse_args(argv)
    if a.against is not None:
        return against(a)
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
    if a.what in ("trust", "all"):
        from .trustbench import main as trust_bench
        print("\n== Trust checks: CPU per fusion message (docs/theory.md section 12)")
        trust_bench([])
    if a.what in ("ros", "all"):
        from .rosbench import ros_chain_bench
        res = ros_chain_bench(a.ros_robots, a.ros_duration, os.path.abspath("out/bench_ros"))
        if a.json:
            with open(os.path.splitext(a.json)[0] + "_ros.json", "w") as f:
                json.dump(res, f, indent=2, sort_keys=True)
    if a.what in ("nonlinear", "all"):
        from .rosbench import nonlinear_bench
        res = nonlinear_bench(a.nonlinear_config, [r for r in a.nonlinear_rules.split(",") if r],
                              os.path.abspath("out/bench_nonlinear"),
                              seeds=[int(x) for x in a.nonlinear_seeds.split(",") if x])
        if a.json:
            with open(os.path.splitext(a.json)[0] + "_nonlinear.json", "w") as f:
                json.dump(res, f, indent=2, sort_keys=True)
    return 0


def _git(*args, cwd=None):
    return subprocess.run(["git"] + list(args), cwd=cwd, check=True, stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE, universal_newlines=True).stdout.strip()


def _tree_env(tree):
    """The environment of a subprocess that must import ``fgddf_ros`` from ``tree`` only."""
    return dict(os.environ, PYTHONPATH=tree, OPENBLAS_NUM_THREADS="1")


def _children_cpu():
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _timed(cmd, tree):
    """Run ``cmd`` in ``tree`` (its ``PYTHONPATH``); returns (wall s, CPU s of its whole process tree).

    The CPU time is the growth of this process's ``RUSAGE_CHILDREN``: the subprocess and every
    descendant it waited for (the study's pool workers), user + system."""
    c0, t0 = _children_cpu(), time.time()
    p = subprocess.Popen(cmd, cwd=tree, env=_tree_env(tree), stdout=subprocess.DEVNULL, start_new_session=True)
    try:
        rc = p.wait()
    finally:
        if p.poll() is None:   # interrupted: stop the figure's whole process group (pool workers too)
            os.killpg(p.pid, signal.SIGTERM)
            p.wait()
    if rc:
        raise subprocess.CalledProcessError(rc, cmd)
    return time.time() - t0, _children_cpu() - c0


def _terminate(signum, frame):
    raise SystemExit("fgddf-bench: stopped by signal %d" % signum)


def _step_round(tree, a, scratch):
    out = os.path.join(scratch, "step.json")
    src = open(benchprobe.__file__).read()
    cfg = os.path.join(tree, "config", os.path.basename(a.config))
    _timed([sys.executable, "-c", src, "step", "--config", cfg, "--runs", str(a.runs), "--steps", str(a.steps),
            "--json", out], tree)
    with open(out) as f:
        return json.load(f)


def _mc_round(tree, a, scratch):
    cfg = os.path.join(tree, "config", "sim_10r12t.yaml")
    return _timed([sys.executable, "-m", benchprobe.cli_module(tree), "montecarlo", cfg, "--runs", str(a.mc_runs),
                   "--rules", "centralized,hs_cf,hs_ci", "--success-prob", "1.0",
                   "--out", os.path.join(scratch, "montecarlo")], tree)


def against(a):
    """``--against REV``: the figures of this tree and of ``REV``, alternating; prints the ratios."""
    if a.rounds < 1:
        raise SystemExit("fgddf-bench: --rounds: must be at least 1, got %d" % a.rounds)
    if a.mc_runs < 1:
        raise SystemExit("fgddf-bench: --mc-runs: must be at least 1, got %d" % a.mc_runs)
    here = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    try:
        sha = _git("rev-parse", "--verify", "--short", a.against + "^{commit}", cwd=here)
    except subprocess.CalledProcessError as e:
        raise SystemExit("fgddf-bench: --against: %r is no revision of %s (%s)" % (a.against, here, e.stderr.strip()))
    head = _git("rev-parse", "--short", "HEAD", cwd=here)
    dirty = bool(_git("status", "--porcelain", "--untracked-files=no", cwd=here))
    me = "this tree (%s%s)" % (head, ", uncommitted changes" if dirty else "")
    tmp = tempfile.mkdtemp(prefix="fgddf-bench-")
    wt = os.path.join(tmp, "rev-" + sha)
    what = {"step", "montecarlo"} if a.what == "all" else {a.what}
    if not what <= {"step", "montecarlo"}:
        raise SystemExit("fgddf-bench: --against: compares 'step' and 'montecarlo' only, not %r" % a.what)
    print("fgddf_ros bench: %s against %s, %d rounds alternating (ABBA), %s" % (
        me, sha, a.rounds, " + ".join(sorted(what))))
    print("machine: %s, %d cores, Python %s" % (platform.processor() or platform.machine(), os.cpu_count(),
                                                platform.python_version()))
    figs = {"this": {"step": [], "mc": []}, "rev": {"step": [], "mc": []}}
    signal.signal(signal.SIGTERM, _terminate)   # a stopped bench still removes its worktree
    try:
        _git("worktree", "add", "--detach", wt, sha, cwd=here)
        trees = {"this": here, "rev": wt}
        for r in range(a.rounds):
            order = ("this", "rev") if r % 2 == 0 else ("rev", "this")
            for who in order:
                scratch = tempfile.mkdtemp(dir=tmp)
                if "step" in what:
                    s = _step_round(trees[who], a, scratch)
                    figs[who]["step"].append(s)
                    print("  round %d %-4s step: hs_cf %.4f ms, centralized %.4f ms" % (
                        r + 1, who, s["hs_cf"]["median_ms"], s["centralized"]["median_ms"]), flush=True)
                if "montecarlo" in what:
                    wall, cpu = _mc_round(trees[who], a, scratch)
                    figs[who]["mc"].append((wall, cpu))
                    print("  round %d %-4s Monte Carlo (%d runs): %.1f s wall, %.1f s CPU" % (
                        r + 1, who, a.mc_runs, wall, cpu), flush=True)
                shutil.rmtree(scratch, ignore_errors=True)
    finally:
        try:
            _git("worktree", "remove", "--force", wt, cwd=here)
        except subprocess.CalledProcessError:
            pass
        shutil.rmtree(tmp, ignore_errors=True)
    rows, res = [], {"against": sha, "head": head, "dirty": dirty, "rounds": a.rounds}
    if "montecarlo" in what:
        cpu = {w: sum(c for _, c in figs[w]["mc"]) for w in figs}
        wall = {w: sum(t for t, _ in figs[w]["mc"]) for w in figs}
        rows.append(["Monte Carlo CPU [s] (%d runs, sum of %d)" % (a.mc_runs, a.rounds),
                     "%.1f" % cpu["this"], "%.1f" % cpu["rev"], "%.2fx" % (cpu["this"] / cpu["rev"])])
        rows.append(["Monte Carlo wall [s] (sum of %d)" % a.rounds,
                     "%.1f" % wall["this"], "%.1f" % wall["rev"], "%.2fx" % (wall["this"] / wall["rev"])])
        res["montecarlo"] = {"cpu_s": cpu, "wall_s": wall, "cpu_ratio": cpu["this"] / cpu["rev"]}
    if "step" in what:
        def med(w, k):
            return float(np.median([s[k]["median_ms"] for s in figs[w]["step"]]))
        st = {w: {k: med(w, k) for k in ("hs_cf", "hs_ci", "centralized")} for w in figs}
        rel = {w: st[w]["hs_cf"] / st[w]["centralized"] for w in figs}
        for k in ("hs_cf", "hs_ci", "centralized"):
            rows.append(["%s step median [ms]" % k, "%.4f" % st["this"][k], "%.4f" % st["rev"][k],
                         "%.2fx" % (st["this"][k] / st["rev"][k])])
        rows.append(["hs_cf step / centralized step", "%.2fx" % rel["this"], "%.2fx" % rel["rev"],
                     "%.2fx" % (rel["this"] / rel["rev"])])
        res["step"] = {"median_ms": st, "hs_cf_to_centralized": rel}
    print(text_table(["figure", "this tree", sha, "this / %s" % sha], rows))
    print("(step: %s, %d runs x %d steps, median over rounds of each round's median; Monte Carlo: sim_10r12t, "
          "centralized,hs_cf,hs_ci; CPU = user + system of the study's process tree)"
          % (os.path.basename(a.config), a.runs, a.steps))
    if a.json:
        with open(a.json, "w") as f:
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
