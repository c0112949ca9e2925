"""Loss sweep: how conservative and how accurate each rule stays as messages and acks are lost.

For every run (seeded), rule, success probability :math:`p` and ack-loss probability, the team is
run on the same simulated data as the centralized and the isolated filters, with the recipient-side
per-link drop draws the ROS node uses (:func:`~fgddf_ros.sim.team.run_team`). Per robot it keeps

* the worst direction :func:`~fgddf_ros.analysis.metrics.worst_direction` over all steps (> 1: more
  confident than the centralized filter somewhere);
* the position RMSE of its shared variables and of all its variables, and their ratios to the
  centralized and isolated filters' RMSE on the same variables;
* the position RMSE of each of its variables against the centralized and isolated filters (the
  per-state evidence: does fusion make any state worse than not communicating?);
* the average NEES of its whole state;
* with ``bound=True``, the same worst direction and RMSE against the information-set bound
  (:mod:`~fgddf_ros.sim.bound`: the centralized filter on the data that reached the robot), a
  stricter reference under loss and on chains.
"""
import numpy as np

from ..analysis.metrics import worst_direction
from .montecarlo import CENTRAL, error_series
from .bound import run_bound
from .recording import simulate
from .team import run_centralized, run_team


def _worst(res, robot, cen, gidx, ref=CENTRAL):
    covs, ccov = res.joint_cov[robot], cen.joint_cov[ref]
    return max(worst_direction(covs[k], ccov[k][np.ix_(gidx, gidx)]) for k in range(len(covs)))


def sweep_run(sc, seed, rules, probs, ack_losses, steps=None, conservative=None, missing=0.0, linearize="mean",
              bound=False):
    """One seeded run of every (rule, p, ack loss); returns ``{(rule, p, ack): {robot: figures}}``.

    ``conservative``: the conservative-filtering scheme (default: the scenario's); ``missing``: the
    probability that each measurement is missing (:meth:`~.recording.Recording.with_missing`), for
    every filter, centralized and isolated included; ``linearize``: ``"truth"`` linearizes every
    filter's nonlinear models at the simulated truth (:meth:`.InformationFilter.linearize_at`), so
    that the worst direction compares information of one linearized system (with ``"mean"``, the
    extended filters' information depends on their own estimates and is not comparable);
    ``bound``: also compare every robot with its information-set bound (:func:`.bound.run_bound`;
    one bound per drop pattern, shared by the rules that had it)."""
    rec = simulate(sc, seed, steps=steps).with_missing(missing)
    cen = run_centralized(sc, rec, linearize=linearize)
    gscope = cen.scopes[CENTRAL]
    robot_vars = {r: list(rb.variables) for r, rb in sc.robots.items()}
    holders = sc.holders
    shared = {r: [v.name for v in vs if len(holders[v]) > 1] for r, vs in robot_vars.items()}
    base = {"cen": error_series(sc, rec, cen, robot_vars),
            "iso": error_series(sc, rec, run_team(sc, rec, rule="isolated", linearize=linearize), robot_vars)}
    bounds = {}     # drop pattern -> (bound, its errors)
    out = {}
    for rule in rules:
        for p in probs:
            for ack in ack_losses:
                res = run_team(sc, rec, rule=rule, success_prob=p, seed=seed, ack_loss=ack,
                               conservative=conservative, linearize=linearize)
                err = error_series(sc, rec, res, robot_vars)
                refs = {"cen": base["cen"], "iso": base["iso"]}
                if bound:
                    pattern = tuple(sorted((link, d.tobytes()) for link, d in res.delivery.items()))
                    if pattern not in bounds:
                        bnd = run_bound(sc, rec, res.delivery, linearize=linearize)
                        bounds[pattern] = (bnd, error_series(sc, rec, bnd, robot_vars))
                    bnd, refs["bnd"] = bounds[pattern]
                figs = {}
                for r in sc.robots:
                    # per result: a robot's scope order depends on its links (isolated: none)
                    gidx = gscope.indices(res.scopes[r])
                    f = {"worst_direction": _worst(res, r, cen, gidx),
                         "nees": float(np.mean(err[(r, None)]["nees"])) / err[(r, None)]["dim"]}
                    if bound:
                        f["worst_direction_bound"] = _worst(res, r, bnd, gidx, ref=r)
                    for label, names in (("shared", shared[r]), ("all", [v.name for v in robot_vars[r]])):
                        if not names:
                            continue
                        sq = {k: np.mean([np.mean(e[(r, n)]["sq_pos"]) for n in names])
                              for k, e in [("rule", err)] + sorted(refs.items())}
                        f["rmse_%s" % label] = float(np.sqrt(sq["rule"]))
                        for k in refs:
                            f["rmse_%s_%s" % (label, k)] = float(np.sqrt(sq[k]))
                    f["variables"] = {n: [float(np.mean(e[(r, n)]["sq_pos"]))
                                          for e in (err, base["cen"], base["iso"])]
                                      for n in (v.name for v in robot_vars[r])}
                    d = res.diagnostics[r]["links"]
                    f["fused_cf"] = sum(l["fused_cf"] for l in d.values())
                    f["fused_ci"] = sum(l["fused_ci"] for l in d.values())
                    figs[r] = f
                out[(rule, p, ack)] = figs
    return out


def summarize(runs):
    """Per (rule, p, ack) and robot: max/median worst direction over runs, RMSE ratios of the
    run-pooled RMSE (shared and all variables, and each variable under ``variables``) to
    centralized and isolated, mean NEES per dim."""
    summary = {}
    for key in runs[0]:
        robots = {}
        for r in runs[0][key]:
            rows = [run[key][r] for run in runs]
            wd = [x["worst_direction"] for x in rows]
            e = {"worst_direction_max": max(wd), "worst_direction_median": float(np.median(wd)),
                 "nees_per_dim": float(np.mean([x["nees"] for x in rows])),
                 "fused_cf": int(sum(x["fused_cf"] for x in rows)),
                 "fused_ci": int(sum(x["fused_ci"] for x in rows))}
            if "worst_direction_bound" in rows[0]:
                wb = [x["worst_direction_bound"] for x in rows]
                e["worst_direction_bound_max"] = max(wb)
                e["worst_direction_bound_median"] = float(np.median(wb))
            for label in ("shared", "all"):
                if "rmse_%s" % label not in rows[0]:
                    continue
                refs = ("", "_cen", "_iso") + (("_bnd",) if "rmse_%s_bnd" % label in rows[0] else ())
                pooled = {k: float(np.sqrt(np.mean([x["rmse_%s%s" % (label, k)] ** 2 for x in rows])))
                          for k in refs}
                e["rmse_%s" % label] = pooled[""]
                e["rmse_%s_to_centralized" % label] = pooled[""] / pooled["_cen"]
                e["rmse_%s_to_isolated" % label] = pooled[""] / pooled["_iso"]
                if "_bnd" in pooled:   # the rule against the best possible, and the best against centralized
                    e["rmse_%s_to_bound" % label] = pooled[""] / pooled["_bnd"]
                    e["rmse_%s_bound_to_centralized" % label] = pooled["_bnd"] / pooled["_cen"]
            # per variable: run-pooled RMSE of the rule, and its ratios to centralized and isolated
            e["variables"] = {}
            for n in rows[0]["variables"]:
                rule_sq, cen_sq, iso_sq = (float(np.mean([x["variables"][n][i] for x in rows])) for i in range(3))
                e["variables"][n] = {"rmse": float(np.sqrt(rule_sq)),
                                     "to_centralized": float(np.sqrt(rule_sq / cen_sq)),
                                     "to_isolated": float(np.sqrt(rule_sq / iso_sq)),
                                     "centralized_to_isolated": float(np.sqrt(cen_sq / iso_sq))}
            robots[r] = e
        summary[key] = robots
    return summary
