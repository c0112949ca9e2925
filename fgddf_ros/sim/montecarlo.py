"""Monte Carlo evaluation of fusion rules on a scenario (offline, no ROS).

Each run simulates one truth and one set of measurements (seeded) and runs every
requested rule on them, so rules are compared on identical data. Per rule, robot
and variable the run keeps the squared position error and the NEES at every step;
:func:`aggregate` turns runs into RMSE (mean and std over runs), averaged NEES with
its chi-square consistency fractions, mean lambda and omega, communication and
compute figures.
"""
import numpy as np

from ..engine import wrap_angle
from ..analysis.runkey import RunKey
from ..analysis.metrics import consistency, nees, nees_bounds
from ..engine import InputError
from .bound import run_bound
from .team import run_rule
from .recording import simulate

CENTRAL = "centralized"
#: the pseudo-rule of the information-set bound (:mod:`.bound`), one per success probability
BOUND = "bound"
#: references: no fusion, no lambda, omega or messages
REFERENCES = (CENTRAL, BOUND)


def error_series(sc, rec, res, robot_vars):
    """Per (robot, variable) and per robot: errors, NEES and predicted variances at every step.

    ``robot_vars`` maps each robot to its variables; the centralized result is
    evaluated on each robot's variables (its marginal over them). Keys:
    ``(robot, var)`` -> ``sq_pos``, ``var_pos`` (trace of the position covariance),
    ``nees``, ``dim`` (+ ``sq_angle``, ``var_angle`` for poses); ``(robot, None)`` ->
    the NEES of the robot's whole state :math:`\\chi^i` and its dimension.
    """
    out = {}
    for robot, variables in robot_vars.items():
        src = CENTRAL if CENTRAL in res.means else robot
        scope = res.scopes[src]
        idx = scope.indices(variables)
        mu_j = res.joint_mean[src][:, idx]
        cov_j = res.joint_cov[src][:, idx][:, :, idx]
        truth = np.concatenate([rec.truth[v][1:] for v in variables], axis=1)
        e_j = truth - mu_j
        o = 0
        for v in variables:
            ang = [o + i for i in sc.specs[v].dynamics.angle_indices]
            if ang:
                e_j[:, ang] = wrap_angle(e_j[:, ang])
            o += v.dim
        out[(robot, None)] = {"nees": nees(e_j, cov_j), "dim": len(idx)}
        o = 0
        for v in variables:
            e = e_j[:, o:o + v.dim]
            cov = cov_j[:, o:o + v.dim, o:o + v.dim]
            pos = list(sc.specs[v].error_components)
            d = {"sq_pos": np.sum(e[:, pos] ** 2, axis=1),
                 "var_pos": np.trace(cov[:, pos][:, :, pos], axis1=1, axis2=2),
                 "nees": nees(e, cov), "dim": v.dim}
            ang = list(sc.specs[v].dynamics.angle_indices)
            if ang:
                d["sq_angle"] = np.sum(e[:, ang] ** 2, axis=1)
                d["var_angle"] = np.trace(cov[:, ang][:, :, ang], axis1=1, axis2=2)
            out[(robot, v.name)] = d
            o += v.dim
    return out


def _entry(sc, rec, res, robot_vars, central):
    entry = {"errors": error_series(sc, rec, res, robot_vars)}
    if central:
        entry["step_time"] = {CENTRAL: res.step_time[CENTRAL]}
    else:
        entry["lam"] = {r: res.lam[r] for r in res.lam}
        entry["omega"] = {r: {nb: w for nb, w in res.omega[r].items()} for r in res.omega}
        entry["floats_sent"] = dict(res.floats_sent)
        entry["messages_sent"] = dict(res.messages_sent)
        entry["step_time"] = dict(res.step_time)
        entry["diagnostics"] = res.diagnostics
    return entry


def run_once(sc, seed, rules, success_prob=None, conservative=None, ci_criterion=None, steps=None,
             success_probs=None, bound=False):
    """Simulate run ``seed`` and evaluate every rule on it; returns plain arrays (picklable).

    Results are keyed by :class:`~fgddf_ros.analysis.runkey.RunKey`: with ``success_probs``
    (a list) the fusing rules run once per probability, keyed ``RunKey(rule, p)``; rules
    that exchange nothing, and every rule without ``success_probs``, ``RunKey(rule)``.
    ``bound``: also the information-set bound of each probability's drop pattern
    (:func:`.bound.run_bound`; every fusing rule draws the same pattern from the run's seed),
    keyed like the fusing rules with the rule :data:`BOUND`.
    """
    rec = simulate(sc, seed, steps=steps)
    robot_vars = {r: list(rb.variables) for r, rb in sc.robots.items()}
    out = {}
    probs = success_probs if success_probs is not None else [success_prob]
    for rule in rules:
        if rule == CENTRAL:
            out[RunKey(rule)] = _entry(sc, rec, run_rule(sc, rec, rule), robot_vars, True)
            continue
        communicates = rule != "isolated"
        for p in (probs if communicates else [None]):
            res = run_rule(sc, rec, rule, success_prob=p, conservative=conservative, ci_criterion=ci_criterion)
            key = RunKey(rule) if (success_probs is None or not communicates) else RunKey(rule, p)
            out[key] = _entry(sc, rec, res, robot_vars, False)
            if bound and communicates:
                bkey = RunKey(BOUND, key.success_prob)
                pattern = {k: v.tobytes() for k, v in res.delivery.items()}
                if bkey not in out:
                    bnd = run_bound(sc, rec, res.delivery)
                    out[bkey] = {"errors": error_series(sc, rec, bnd, robot_vars), "pattern": pattern}
                elif out[bkey]["pattern"] != pattern:
                    raise InputError("--bound: %s drew another drop pattern than the rules before it at p = %s "
                                     "(run %d): one bound per pattern is not defined" % (rule, key.success_prob, seed))
    for key in [k for k in out if k.rule == BOUND]:
        del out[key]["pattern"]
    return out


def aggregate(sc, runs, alpha=0.05):
    """Summarize a list of :func:`run_once` outputs.

    Returns ``{RunKey: {"robots": {robot: {...}}, "variables": {(robot, var): {...}}}}`` with
    RMSE mean/std over runs (per run: RMSE over steps), NEES figures and costs.
    """
    N = len(runs)
    rules = list(runs[0])
    summary = {}
    for rule in rules:
        keys = [k for k in runs[0][rule]["errors"] if k[1] is not None]
        per_var = {}
        for key in keys:
            sq = np.array([run[rule]["errors"][key]["sq_pos"] for run in runs])    # (N, K)
            ne = np.array([run[rule]["errors"][key]["nees"] for run in runs])
            dim = runs[0][rule]["errors"][key]["dim"]
            avg = ne.mean(axis=0)
            two, below = consistency(avg, N, dim, alpha)
            per_run = np.sqrt(sq.mean(axis=1))
            d = {"rmse": float(np.sqrt(sq.mean())), "rmse_run_mean": float(per_run.mean()),
                 "rmse_run_std": float(per_run.std()), "nees_mean": float(ne.mean()), "dim": dim,
                 "nees_consistent": two, "nees_not_overconfident": below,
                 "nees_bounds": nees_bounds(N, dim, alpha), "nees_avg_series": avg}
            if "sq_angle" in runs[0][rule]["errors"][key]:
                sa = np.array([run[rule]["errors"][key]["sq_angle"] for run in runs])
                d["heading_rmse"] = float(np.sqrt(sa.mean()))
            per_var[key] = d
        robots = {}
        for robot, rb in sc.robots.items():
            tk = [(robot, v.name) for v in rb.variables if v.kind.value == "target"]
            sq = np.array([[run[rule]["errors"][k]["sq_pos"] for k in tk] for run in runs])  # N, nt, K
            rr = {}
            ne = np.array([run[rule]["errors"][(robot, None)]["nees"] for run in runs])
            dim = runs[0][rule]["errors"][(robot, None)]["dim"]
            two, below = consistency(ne.mean(axis=0), N, dim, alpha)
            rr.update({"nees_dim": dim, "nees_mean": float(ne.mean()), "nees_two_sided": two,
                       "nees_not_overconfident": below, "nees_bounds": nees_bounds(N, dim, alpha),
                       "nees_avg_series": ne.mean(axis=0)})
            pk = [(robot, v.name) for v in rb.variables if v.kind.value == "pose"]
            if pk:
                sp = np.array([run[rule]["errors"][pk[0]]["sq_pos"] for run in runs])
                sa = np.array([run[rule]["errors"][pk[0]]["sq_angle"] for run in runs])
                rr["pose_rmse"] = float(np.sqrt(sp.mean()))
                rr["heading_rmse"] = float(np.sqrt(sa.mean()))
            if tk:
                per_run = np.sqrt(sq.mean(axis=(1, 2)))
                rr["target_rmse_mean"] = float(per_run.mean())
                rr["target_rmse_std"] = float(per_run.std())
            if rule.rule not in REFERENCES:
                lam = np.array([run[rule]["lam"][robot] for run in runs])
                rr["lambda_mean"] = float(lam.mean())
                rr["lambda_series"] = lam.mean(axis=0)
                om = [w for run in runs for w in run[rule]["omega"][robot].values()]
                om = np.concatenate(om) if om else np.array([])
                om = om[np.isfinite(om)]
                rr["omega_mean"] = float(om.mean()) if om.size else None
                K = len(rr["lambda_series"])
                rr["floats_per_step"] = float(np.mean([run[rule]["floats_sent"][robot] for run in runs]) / K)
                rr["messages_per_step"] = float(np.mean([run[rule]["messages_sent"][robot] for run in runs]) / K)
                st = np.concatenate([run[rule]["step_time"][robot] for run in runs])
            elif rule.rule == CENTRAL:
                st = np.concatenate([run[rule]["step_time"][CENTRAL] for run in runs])
            else:
                st = None   # the bound: an evaluation, not a filter anyone runs
            if st is not None:
                rr["step_time_median"] = float(np.median(st))
                rr["step_time_p95"] = float(np.percentile(st, 95))
            robots[robot] = rr
        summary[rule] = {"variables": per_var, "robots": robots}
    _reference_ratios(sc, runs, summary)
    return summary


def _pooled(runs, key, variables, field):
    """Sum over runs, variables and steps of an error series' ``field`` (``sq_pos``, ``var_pos``)."""
    return float(sum(run[key]["errors"][v][field].sum() for run in runs for v in variables))


def _reference_ratios(sc, runs, summary):
    """Each fusing rule's position RMSE and model standard deviation (the square root of the mean
    trace of its own position covariance: no Monte Carlo noise in it) against the centralized
    filter and, where the study has it, the information-set bound of the same drop pattern; per
    robot, over its targets (``target_*``) and over its shared variables (``shared_*``, those
    another robot estimates too). Added to the robots' entries of ``summary``:
    ``<set>_rmse_to_<ref>`` and ``<set>_std_to_<ref>``."""
    holders = sc.holders
    for key in summary:
        if key.rule in REFERENCES:
            continue
        refs = {"centralized": RunKey(CENTRAL), "bound": RunKey(BOUND, key.success_prob)}
        for robot, rb in sc.robots.items():
            rr = summary[key]["robots"][robot]
            sets = {"target": [(robot, v.name) for v in rb.variables if v.kind.value == "target"],
                    "shared": [(robot, v.name) for v in rb.variables if len(holders.get(v, ())) > 1]}
            for ref_name, ref in refs.items():
                if ref not in summary:
                    continue
                for set_name, vs in sets.items():
                    if not vs:
                        continue
                    for field, label in (("sq_pos", "rmse"), ("var_pos", "std")):
                        own, base = _pooled(runs, key, vs, field), _pooled(runs, ref, vs, field)
                        rr["%s_%s_to_%s" % (set_name, label, ref_name)] = float(np.sqrt(own / base)) if base > 0 \
                            else None
