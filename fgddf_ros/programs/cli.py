"""The ``fgddf`` command line (offline, no ROS needed).

Subcommands
-----------
montecarlo CONFIG   seeded Monte Carlo study of fusion rules (parallel over runs)
scaling             per-robot step time of chain networks of growing size
evaluate BAG...     errors, NEES, lambda/omega and link counts of recorded runs
replay BAG          re-run the engine on a bag's measurements (same or other settings)
losssweep CONFIG    worst direction and accuracy of rules under message and ack loss
experiment CONFIG   the whole team over ROS (private roscore, one robot.launch per robot,
                    recorder), then its evaluation; needs ROS
run-bag MOCAP.bag   the whole team over ROS on a recorded motion-capture bag (sim time), then
                    its evaluation against the bag's motion capture; needs ROS
"""
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # one BLAS thread per worker process

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from ..engine.errors import FgddfError  # noqa: E402
from . import experiment, runbag  # noqa: E402
from .cluster import cluster_workers, run_tasks, scenario_file, scenario_source  # noqa: E402
from ..engine.fusion import RULES, message_floats  # noqa: E402
from ..analysis.runkey import RunKey  # noqa: E402
from ..sim.montecarlo import BOUND, CENTRAL, REFERENCES, aggregate, run_once  # noqa: E402
from ..sim.losssweep import summarize, sweep_run  # noqa: E402
from ..analysis.report import fmt, markdown_table, progress, text_table  # noqa: E402
from ..scenario.loader import check_topology, load_scenario  # noqa: E402
from ..scenario.spec import probability  # noqa: E402

#: the paper's Table III (5 robots, mean RMSE +- spread [m]), for side-by-side reports
PAPER_TABLE_III = {
    "robot1": ("0.26 ± 0.16", "0.29 ± 0.38", "0.45 ± 0.63"),
    "robot2": ("0.23 ± 0.14", "0.38 ± 0.52", "0.54 ± 0.74"),
    "robot3": ("0.24 ± 0.12", "0.32 ± 0.39", "0.65 ± 0.73"),
    "robot4": ("0.31 ± 0.23", "0.47 ± 0.55", "0.61 ± 0.67"),
    "robot5": ("0.55 ± 0.21", "1.69 ± 1.83", "1.63 ± 1.47"),
}


class UsageError(FgddfError, ValueError):
    """A command-line argument is invalid (the message names it)."""


def _floats(text, name, low=0.0, high=1.0):
    try:
        vals = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise UsageError("--%s: expected comma-separated numbers, got %r" % (name, text))
    for v in vals:
        if not low <= v <= high:
            raise UsageError("--%s: %r is outside [%g, %g]" % (name, v, low, high))
    if not vals:
        raise UsageError("--%s: no value given" % name)
    return vals


def _rules(text, sc=None):
    """The rules of ``--rules``; with the scenario ``sc``, each checked against its network here,
    before any worker starts (hs_cf on a loop)."""
    rules = [r.strip() for r in text.split(",") if r.strip()]
    known = set(RULES) | {CENTRAL}
    for r in rules:
        if r not in known:
            raise UsageError("--rules: unknown rule %r (known: %s)" % (r, ", ".join(sorted(known))))
    if not rules:
        raise UsageError("--rules: no rule given")
    if sc is not None:
        for r in rules:
            if r != CENTRAL:
                check_topology(sc.robots, sc.links, r)
    return rules


# ---------------------------------------------------------------------------
# montecarlo
# ---------------------------------------------------------------------------
_WORKER = {}


def _scenario(config):
    """The scenario of a task (loaded once per worker process): ``config`` is
    :func:`~.cluster.scenario_source`'s (path, text), found or written on this machine."""
    sc = _WORKER.get(config)
    if sc is None:
        sc = _WORKER[config] = load_scenario(scenario_file(config))
    return sc


def _mc_worker(args):
    config, seed, rules, probs, conservative, ci, steps, bound = args
    sc = _scenario(config)
    return run_once(sc, seed, rules, conservative=conservative, ci_criterion=ci, steps=steps,
                    success_probs=probs, bound=bound)


def _json_robot(rr):
    return {k: v for k, v in rr.items() if not k.endswith("_series") and not k.startswith("step_time")}


def summary_json(sc, summary, meta):
    """The deterministic part of a summary (no timings), JSON-ready."""
    out = dict(meta)
    res = {}
    for key, s in summary.items():
        res[key.name] = {
            "rule": key.rule, "success_prob": key.success_prob,
            "robots": {r: _json_robot(rr) for r, rr in s["robots"].items()},
            "variables": {"%s/%s" % k: {kk: vv for kk, vv in d.items() if not kk.endswith("_series")}
                          for k, d in s["variables"].items()},
        }
    out["results"] = res
    return out


def timing_json(sc, summary, runs, steps):
    out = {}
    for key, s in summary.items():
        if key.rule == BOUND:   # an evaluation, not a filter: no step time
            continue
        out[key.name] = {r: {"step_time_median_ms": rr["step_time_median"] * 1e3,
                                  "step_time_p95_ms": rr["step_time_p95"] * 1e3}
                              for r, rr in s["robots"].items()}
    return out


def table3(sc, summary, probs, rules):
    """The paper's Table III layout: per robot, target RMSE mean ± std for each rule."""
    parts = []
    for p in probs:
        cols = [r for r in rules if r != "isolated"] + (["isolated"] if "isolated" in rules else [])
        header = ["robot"] + ["%s" % c for c in cols]
        ratio_cols = [c for c in cols if c not in (CENTRAL, "isolated")] if CENTRAL in rules else []
        header += ["%s / centralized" % c for c in ratio_cols]
        header += ["NEES in 95%% / below r2 (%s)" % c for c in cols]
        paper = sc.name.startswith("sim_5r6t")
        if paper:
            header += ["paper centralized", "paper HS-CF", "paper HS-CI"]
        rows = []
        for robot in sc.robots:
            row = [robot]
            vals = {}
            for c in cols:
                key = RunKey(c) if c in (CENTRAL, "isolated") else RunKey(c, p)
                rr = summary[key]["robots"][robot]
                vals[c] = rr.get("target_rmse_mean")
                row.append("%s ± %s" % (fmt(rr.get("target_rmse_mean")), fmt(rr.get("target_rmse_std"))))
            for c in ratio_cols:
                row.append(fmt(vals[c] / vals[CENTRAL], "%.2f"))
            for c in cols:
                key = RunKey(c) if c in (CENTRAL, "isolated") else RunKey(c, p)
                rr = summary[key]["robots"][robot]
                row.append("%.0f %% / %.0f %%" % (100 * rr["nees_two_sided"], 100 * rr["nees_not_overconfident"]))
            if paper:
                row += list(PAPER_TABLE_III.get(robot, ("-", "-", "-")))
            rows.append(row)
        parts.append(("success probability %g" % p, header, rows))
    return parts


def reference_table(sc, summary, probs, rules):
    """Per success probability, each fusing rule's ratios to the centralized filter and to the
    information-set bound (with ``--bound``): position RMSE and the model standard deviation (from
    the filters' own covariances, without Monte Carlo noise), over each robot's shared variables,
    with the worst robot last."""
    fusing = [r for r in rules if r not in (CENTRAL, "isolated")]
    refs = [ref for ref in ("centralized", "bound")
            if any(("shared_rmse_to_%s" % ref) in rr for s in summary.values() for rr in s["robots"].values())]
    if not fusing or not refs:
        return []
    parts = []
    for p in probs:
        header = ["robot"] + ["%s %s / %s" % (r, what, ref) for r in fusing for ref in refs for what in ("RMSE", "std")]
        rows, worst = [], {}
        for robot in sc.robots:
            row = [robot]
            for r in fusing:
                rr = summary[RunKey(r, p)]["robots"][robot]
                for ref in refs:
                    for what in ("rmse", "std"):
                        x = rr.get("shared_%s_to_%s" % (what, ref))
                        row.append(fmt(x, "%.3f"))
                        if x is not None:
                            k = (r, ref, what)
                            worst[k] = max(worst.get(k, x), x)
            rows.append(row)
        rows.append(["worst robot"] + [fmt(worst.get((r, ref, w)), "%.3f") for r in fusing for ref in refs
                                       for w in ("rmse", "std")])
        parts.append(("shared variables against the references, success probability %g (RMSE: from the errors; "
                      "std: the filters' own position covariances)" % p, header, rows))
    return parts


def cmd_montecarlo(a):
    sc = load_scenario(a.config)
    rules = _rules(a.rules, sc)
    probs = _floats(a.success_prob, "success-prob")
    if a.runs < 1:
        raise UsageError("--runs: must be at least 1, got %d" % a.runs)
    jobs = a.jobs or os.cpu_count() or 1
    steps = a.steps or sc.steps
    os.makedirs(a.out, exist_ok=True)
    config = scenario_source(a.config)
    tasks = [(config, seed, rules, probs, a.conservative, a.ci_criterion, steps, a.bound)
             for seed in range(a.seed, a.seed + a.runs)]
    t0 = time.time()
    runs = run_tasks(_mc_worker, tasks, jobs=jobs, scheduler=a.scheduler)
    wall = time.time() - t0
    if a.scheduler:
        jobs = cluster_workers(a.scheduler)
    summary = aggregate(sc, runs)
    meta = {"scenario": sc.name, "config": os.path.basename(a.config), "runs": a.runs,
            "first_seed": a.seed, "steps": steps, "rules": rules, "success_probs": probs,
            "conservative": a.conservative or sc.conservative,
            "ci_criterion": a.ci_criterion or sc.ci_criterion, "alpha": 0.05}
    with open(os.path.join(a.out, "summary.json"), "w") as f:
        json.dump(summary_json(sc, summary, meta), f, indent=1, sort_keys=True)
    timing = timing_json(sc, summary, runs, steps)
    timing["wall_time_s"] = wall
    timing["jobs"] = jobs
    timing["scheduler"] = a.scheduler
    with open(os.path.join(a.out, "timing.json"), "w") as f:
        json.dump(timing, f, indent=1, sort_keys=True)
    md = ["# %s: %d runs x %d steps (seeds %d-%d)\n" % (sc.name, a.runs, steps, a.seed, a.seed + a.runs - 1),
          "Target position RMSE [m], mean ± std over runs of each run's RMSE over the robot's targets "
          "and steps; NEES of the robot's whole state, fraction of steps inside the two-sided 95 %% "
          "chi-square interval / below its upper bound.\n"]
    for title, header, rows in table3(sc, summary, probs, rules) + reference_table(sc, summary, probs, rules):
        md += ["## %s\n" % title, markdown_table(header, rows), ""]
        print("\n%s\n%s" % (title, text_table(header, rows)))
    md += ["", "## Communication and compute per robot and step\n"]
    crow = []
    for key, s in summary.items():
        if key.rule in REFERENCES:
            continue
        for robot, rr in s["robots"].items():
            crow.append([key.name, robot, fmt(rr.get("floats_per_step"), "%.1f"),
                         fmt(8 * rr["floats_per_step"] if rr.get("floats_per_step") is not None else None, "%.0f"),
                         fmt(rr.get("lambda_mean")), fmt(rr.get("omega_mean")),
                         fmt(rr["step_time_median"] * 1e3, "%.3f")])
    chead = ["rule", "robot", "floats sent/step", "bytes/step", "mean lambda", "mean omega", "step [ms]"]
    md.append(markdown_table(chead, crow))
    if RunKey(CENTRAL) in summary:
        n = sum(v.dim for v in sc.global_variables)
        md += ["", "Centralized step (global %d states): %.3f ms median. Homogeneous fusion of the "
               "global state would send %d floats per message (n(n+3)/2)."
               % (n, summary[RunKey(CENTRAL)]["robots"][next(iter(sc.robots))]["step_time_median"] * 1e3,
                  message_floats(n))]
    with open(os.path.join(a.out, "table.md"), "w") as f:
        f.write("\n".join(md) + "\n")
    from ..analysis.plots import error_figure, lambda_figure
    robot = a.plot_robot or ("robot6" if "robot6" in sc.robots else list(sc.robots)[len(sc.robots) // 2])
    if robot not in sc.robots:
        raise UsageError("--plot-robot: unknown robot %r (known: %s)" % (robot, ", ".join(sc.robots)))
    fused = [k for k in summary if k.success_prob is not None]
    error_figure(sc, runs, robot, fused + ([RunKey(CENTRAL)] if RunKey(CENTRAL) in summary else []),
                 os.path.join(a.out, "errors_%s.png" % robot), sc.dt)
    lambda_figure(sc, summary, robot, [k for k in fused if k.rule != BOUND], os.path.join(a.out, "lambda_%s.png" % robot),
                  sc.dt)
    print("\nwrote %s/{summary.json, timing.json, table.md, errors_%s.png, lambda_%s.png} "
          "(%d runs in %.1f s on %d %s)" % (a.out, robot, robot, a.runs, wall, jobs,
                                            "cluster threads at %s" % a.scheduler if a.scheduler else "processes"))
    return 0


# ---------------------------------------------------------------------------
# scaling
# ---------------------------------------------------------------------------
def cmd_scaling(a):
    from ..scenario.chain import chain_scenario
    from ..analysis.plots import line_figure
    from ..sim.team import run_centralized, run_team
    from ..sim.recording import simulate
    sizes = [int(x) for x in _floats(a.sizes, "sizes", 2, 10000)]
    os.makedirs(a.out, exist_ok=True)
    res = {"sizes": sizes, "steps": a.steps, "per_robot_ms": {}, "centralized_ms": []}
    for rule in ("hs_cf", "hs_ci"):
        res["per_robot_ms"][rule] = []
    for n in progress(sizes, len(sizes), "chains"):
        sc = load_scenario(chain_scenario(n, steps=a.steps))
        rec = simulate(sc, a.seed, steps=a.steps)
        for rule in ("hs_cf", "hs_ci"):
            t = run_team(sc, rec, rule=rule).step_time
            res["per_robot_ms"][rule].append(1e3 * float(np.median(np.concatenate(list(t.values())))))
        if n <= a.max_centralized:
            res["centralized_ms"].append(1e3 * float(np.median(run_centralized(sc, rec).step_time[CENTRAL])))
        else:
            res["centralized_ms"].append(None)
    for rule, ts in res["per_robot_ms"].items():
        res["growth_%s_first_to_last" % rule] = ts[-1] / ts[0]
    with open(os.path.join(a.out, "scaling.json"), "w") as f:
        json.dump(res, f, indent=1)
    series = {"%s per robot" % r: ts for r, ts in res["per_robot_ms"].items()}
    cx = [c for c in res["centralized_ms"] if c is not None]
    if cx:
        series["centralized (whole team)"] = cx + [np.nan] * (len(sizes) - len(cx))
    line_figure(sizes, series, "robots in the chain", "median step time [ms]",
                "Per-robot step time vs network size", os.path.join(a.out, "scaling.png"), logy=True)
    rows = [[n] + [fmt(res["per_robot_ms"][r][i], "%.3f") for r in ("hs_cf", "hs_ci")]
            + [fmt(res["centralized_ms"][i], "%.2f")] for i, n in enumerate(sizes)]
    print(text_table(["robots", "hs_cf per robot [ms]", "hs_ci per robot [ms]", "centralized [ms]"], rows))
    print("growth %d -> %d robots: hs_cf %.2fx, hs_ci %.2fx; wrote %s/scaling.{json,png}"
          % (sizes[0], sizes[-1], res["growth_hs_cf_first_to_last"], res["growth_hs_ci_first_to_last"], a.out))
    return 0


# ---------------------------------------------------------------------------
# evaluate, replay
# ---------------------------------------------------------------------------
def cmd_evaluate(a):
    from ..analysis.evaluate import evaluate
    from ..analysis.truth import load_truth
    _, written = evaluate(a.bags, a.out, truth=load_truth(a.truth) if a.truth else None)
    print("\nwrote %s/{%s}" % (a.out, ", ".join(written)))
    return 0


def cmd_replay(a):
    from ..analysis.bagio import read_bag
    from ..analysis.evaluate import evaluate_estimates, link_counts, scenario_of, write_outputs
    from ..analysis.replay import REPLAY_RTOL, check_replay, rerun
    from ..analysis.centralized import NoCentralizedReference, compare_to_centralized
    from ..analysis.truth import from_bag_data
    bag = read_bag(a.bag)
    sc = scenario_of(bag)
    if a.success_prob is not None:
        probability(a.success_prob, "--success-prob")
    if a.rule is not None and a.rule not in RULES:
        raise UsageError("--rule: unknown rule %r (known: %s)" % (a.rule, ", ".join(sorted(RULES))))
    same = a.rule is None and a.success_prob is None and a.seed is None and a.conservative is None
    if same:
        checks = check_replay(bag, sc)
        print("replay with the recorded settings (tolerance: scaled difference <= %.0e):" % REPLAY_RTOL)
        for c in checks.values():
            print("  " + c.line())
        ok = all(c.ok for c in checks.values())
        estimates, settings = bag.estimates, bag.settings
    else:
        estimates, settings, _ = rerun(bag, sc, rule=a.rule, success_prob=a.success_prob, seed=a.seed,
                                       conservative=a.conservative)
        ok = True
    summary, series = evaluate_estimates(bag, sc, estimates, settings)
    summary["bag"] = "%s (replay%s)" % (os.path.basename(a.bag), "" if same else
                                        ": rule %s, p %s, seed %s" % (a.rule, a.success_prob, a.seed))
    if same:
        summary["links"] = link_counts(bag)
    else:   # the re-run team against the bag's centralized filter (worst direction, RMSE ratios)
        try:
            summary["centralized"] = compare_to_centralized(bag, sc, from_bag_data(bag), estimates)
        except NoCentralizedReference as e:
            summary["centralized"] = {"unavailable": str(e)}
    written = write_outputs([(summary, series, sc)], a.out)
    print("\nwrote %s/{%s}" % (a.out, ", ".join(written)))
    return 0 if ok else 1


SCHEDULER_HELP = ("run the seeds on the Dask distributed cluster whose scheduler is at ADDRESS "
                  "(tcp://host:8786); --jobs is then ignored (default: a local process pool)")


def build_parser():
    p = argparse.ArgumentParser(prog="fgddf", description="fgddf_ros offline tools")
    sub = p.add_subparsers(dest="command")
    m = sub.add_parser("montecarlo", help="Monte Carlo study of fusion rules on a scenario")
    m.add_argument("config", help="scenario YAML")
    m.add_argument("--runs", type=int, default=50, help="number of runs (default %(default)s)")
    m.add_argument("--rules", default="centralized,hs_cf,hs_ci",
                   help="comma-separated: centralized, hs_cf, hs_ci, hs_ici, naive, isolated (default %(default)s)")
    m.add_argument("--success-prob", default="1.0",
                   help="message success probability, or a comma-separated list (e.g. 1.0,0.5)")
    m.add_argument("--seed", type=int, default=0, help="seed of the first run; run i uses seed+i")
    m.add_argument("--out", default="out/montecarlo", help="output directory (default %(default)s)")
    m.add_argument("--bound", action="store_true",
                   help="also the information-set bound of each drop pattern (the centralized filter on the "
                        "data that reached each robot): a 'bound' column and each rule's ratios to it")
    m.add_argument("--jobs", type=int, default=0, help="worker processes (default: all cores)")
    m.add_argument("--scheduler", default=None, metavar="ADDRESS", help=SCHEDULER_HELP)
    m.add_argument("--steps", type=int, default=0, help="steps per run (default: the scenario's)")
    m.add_argument("--conservative", default=None, choices=["none", "uniform", "conditional"],
                   help="conservative filtering (default: the scenario's)")
    m.add_argument("--ci-criterion", default=None, choices=["logdet", "trace"])
    m.add_argument("--plot-robot", default=None, help="robot of the error figure (default robot6 or middle)")
    m.set_defaults(func=cmd_montecarlo)
    s = sub.add_parser("scaling", help="per-robot step time for chains of growing size")
    s.add_argument("--sizes", default="10,20,50,100", help="chain sizes (default %(default)s)")
    s.add_argument("--steps", type=int, default=60, help="steps per size (default %(default)s)")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--max-centralized", type=int, default=50,
                   help="largest chain for which the centralized filter is timed (default %(default)s)")
    s.add_argument("--out", default="out/scaling")
    s.set_defaults(func=cmd_scaling)
    e = sub.add_parser("evaluate", help="evaluate recorded bags against the motion-capture truth")
    e.add_argument("bags", nargs="+", help="bags recorded by launch/experiment.launch (or the robots)")
    e.add_argument("--out", default="out/evaluate", help="output directory (default %(default)s)")
    e.add_argument("--truth", default=None, metavar="FILE",
                   help="ground truth of the targets: CSV or JSON of (time, name, x, y) with name a body or "
                        "variable, or a bag with the motion-capture topics (default: the bag's own)")
    e.set_defaults(func=cmd_evaluate)
    r = sub.add_parser("replay", help="re-run the engine on a bag's recorded measurements")
    r.add_argument("bag")
    r.add_argument("--rule", default=None, help="fusion rule (default: the recorded one)")
    r.add_argument("--success-prob", type=float, default=None, help="success probability (default: recorded)")
    r.add_argument("--seed", type=int, default=None, help="drop seed (default: recorded)")
    r.add_argument("--conservative", default=None, choices=["none", "uniform", "conditional"])
    r.add_argument("--out", default="out/replay", help="output directory (default %(default)s)")
    r.set_defaults(func=cmd_replay)
    ls = sub.add_parser("losssweep", help="worst direction and accuracy under message and ack loss")
    ls.add_argument("config", help="scenario YAML")
    ls.add_argument("--rules", default="hs_cf,hs_ci", help="comma-separated fusing rules (default hs_cf,hs_ci)")
    ls.add_argument("--success-prob", default="0.05,0.1,0.3,0.5,0.9,1.0",
                    help="comma-separated message success probabilities")
    ls.add_argument("--ack-loss", default="0", help="comma-separated ack-loss probabilities (default 0)")
    ls.add_argument("--runs", type=int, default=20, help="seeded runs (default 20)")
    ls.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    ls.add_argument("--steps", type=int, default=None, help="steps per run (default: the scenario's)")
    ls.add_argument("--jobs", type=int, default=None, help="worker processes (default: all cores)")
    ls.add_argument("--scheduler", default=None, metavar="ADDRESS", help=SCHEDULER_HELP)
    ls.add_argument("--out", default="out/losssweep", help="output directory (default %(default)s)")
    ls.add_argument("--conservative", default=None, choices=["none", "uniform", "conditional"],
                    help="conservative filtering (default: the scenario's)")
    ls.add_argument("--missing", type=float, default=0.0, metavar="Q",
                    help="probability that each measurement is missing (seeded; irregular measurement sets, "
                         "as late measurements over a lossy network; default 0)")
    ls.add_argument("--linearize", default="mean", choices=["mean", "truth"],
                    help="where nonlinear models are linearized: 'mean' (the robots' extended filters, default) "
                         "or 'truth' (every filter about the simulated truth, so that the worst direction "
                         "compares one linearized system; docs/conservative.md)")
    ls.add_argument("--bound", action="store_true",
                    help="also compare each robot with its information-set bound: the centralized filter "
                         "run on the measurements that reached the robot through delivered messages "
                         "(worst direction and RMSE; a stricter reference than the centralized filter "
                         "under loss and on chains; slower)")
    ls.set_defaults(func=cmd_losssweep)
    x = sub.add_parser("experiment", help="run a scenario's whole team over ROS, then evaluate the bag")
    experiment.add_arguments(x)
    x.add_argument("--out", default="out/experiment", help="output directory (default %(default)s)")
    x.add_argument("--conservative", default=None, choices=["none", "uniform", "conditional"])
    x.set_defaults(func=experiment.run_and_evaluate)
    rb = sub.add_parser("run-bag", help="run a scenario's whole team over ROS on a recorded motion-capture bag, "
                                        "then evaluate against the bag's motion capture")
    runbag.add_arguments(rb)
    rb.set_defaults(func=runbag.run_and_evaluate)
    return p


def _ls_worker(args):
    config, seed, rules, probs, acks, steps, conservative, missing, linearize, bound = args
    sc = _scenario(config)
    return sweep_run(sc, seed, rules, probs, acks, steps=steps, conservative=conservative, missing=missing,
                     linearize=linearize, bound=bound)


def cmd_losssweep(a):
    from ..analysis.plots import losssweep_figure
    sc = load_scenario(a.config)
    rules = _rules(a.rules, sc)
    if CENTRAL in rules or "isolated" in rules:
        raise UsageError("--rules: give fusing rules only (centralized and isolated are the references)")
    probs = _floats(a.success_prob, "success-prob")
    acks = _floats(a.ack_loss, "ack-loss")
    if a.runs < 1:
        raise UsageError("--runs: must be at least 1, got %d" % a.runs)
    steps = a.steps or sc.steps
    jobs = a.jobs or os.cpu_count() or 1
    os.makedirs(a.out, exist_ok=True)
    if not 0.0 <= a.missing < 1.0:
        raise UsageError("--missing: a probability in [0, 1), got %g" % a.missing)
    config = scenario_source(a.config)
    tasks = [(config, seed, rules, probs, acks, steps, a.conservative, a.missing, a.linearize,
              a.bound) for seed in range(a.seed, a.seed + a.runs)]
    runs = run_tasks(_ls_worker, tasks, jobs=jobs, scheduler=a.scheduler)
    summary = summarize(runs)
    doc = {"scenario": sc.name, "config": os.path.basename(a.config), "runs": a.runs, "first_seed": a.seed,
           "conservative": a.conservative or sc.conservative, "missing": a.missing, "linearize": a.linearize,
           "bound": a.bound,
           "steps": steps, "results": [{"rule": k[0], "success_prob": k[1], "ack_loss": k[2], "robots": v}
                                       for k, v in summary.items()]}
    with open(os.path.join(a.out, "losssweep.json"), "w") as f:
        json.dump(doc, f, indent=1, sort_keys=True)
    header = ["rule", "p", "acks lost", "worst direction (max)", "median", "shared RMSE / cen",
              "shared RMSE / iso", "all RMSE / iso (worst)", "states worse than iso", "NEES/dim", "fused cf / ci"]
    if a.bound:
        header += ["worst direction / bound (max)", "shared RMSE / bound", "bound / cen (shared)"]
    rows, state_rows = [], []
    for (rule, p, ack), robots in summary.items():
        rs = robots.values()
        rows.append([rule, "%g" % p, "%.0f %%" % (100 * ack), "%.6f" % max(r["worst_direction_max"] for r in rs),
                     "%.6f" % max(r["worst_direction_median"] for r in rs),
                     fmt(max(r.get("rmse_shared_to_centralized", float("nan")) for r in rs), "%.3f"),
                     fmt(max(r.get("rmse_shared_to_isolated", float("nan")) for r in rs), "%.3f"),
                     fmt(max(r["rmse_all_to_isolated"] for r in rs), "%.3f"),
                     "%d / %d" % (sum(v["to_isolated"] > 1.0 for r in rs for v in r["variables"].values()),
                                  sum(len(r["variables"]) for r in rs)),
                     fmt(max(r["nees_per_dim"] for r in rs), "%.2f"),
                     "%d / %d" % (sum(r["fused_cf"] for r in rs), sum(r["fused_ci"] for r in rs))])
        if a.bound:
            rows[-1] += ["%.6f" % max(r["worst_direction_bound_max"] for r in rs),
                         fmt(max(r.get("rmse_shared_to_bound", float("nan")) for r in rs), "%.3f"),
                         fmt(max(r.get("rmse_shared_bound_to_centralized", float("nan")) for r in rs), "%.3f")]
        for robot, r in robots.items():
            for name, v in r["variables"].items():
                state_rows.append([rule, "%g" % p, "%.0f %%" % (100 * ack), robot, name, "%.3f" % v["rmse"],
                                   "%.3f" % v["to_centralized"], "%.3f" % v["to_isolated"],
                                   "%.3f" % v["centralized_to_isolated"]])
    title = "%s: %d runs x %d steps (seeds %d-%d), conservative '%s'%s; worst robot per row" % (
        sc.name, a.runs, steps, a.seed, a.seed + a.runs - 1, a.conservative or sc.conservative,
        ", %g %% of measurements missing" % (100 * a.missing) if a.missing else "")
    if a.linearize == "truth":
        title += "; every filter linearized at the truth"
    if a.bound:
        title += "; bound: the centralized filter on the data that reached the robot"
    state_header = ["rule", "p", "acks lost", "robot", "variable", "RMSE [m]", "/ centralized", "/ isolated",
                    "centralized / isolated"]
    with open(os.path.join(a.out, "table.md"), "w") as f:
        f.write("# %s\n\n%s\n\n## Every state: position RMSE, run-pooled\n\n%s\n"
                % (title, markdown_table(header, rows), markdown_table(state_header, state_rows)))
    print(title)
    print(text_table(header, rows))
    losssweep_figure(summary, rules, probs, acks, os.path.join(a.out, "losssweep.png"), title)
    print("wrote %s" % ", ".join(os.path.join(a.out, f) for f in ("losssweep.json", "table.md", "losssweep.png")))
    return 0


def main(argv=None):
    p = build_parser()
    a = p.parse_args(argv)
    if not getattr(a, "func", None):
        p.print_help()
        return 2
    try:
        return a.func(a)
    except FgddfError as e:
        print("fgddf: error: %s" % e, file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
