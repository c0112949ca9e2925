"""Monte Carlo evaluation of fusion rules on a scenario (offline, no ROS).

Each run simulates one truth and one set of measurements (seeded) and runs every
requested rule on them, so rules are compared on identical data. Per rule, robot
and variable the run keeps the squared position error and the NEES at every step;
:func:`aggregate` turns runs into RMSE (mean and std over runs), averaged NEES with
its chi-square consistency fractions, mean lambda and omega, communication and
compute figures.
"""
import numpy as np

from .metrics import consistency, nees, nees_bounds
from .run import run_rule
from .sim import simulate

CENTRAL = "centralized"


def error_series(sc, rec, res, robot_vars):
    """Per (robot, variable): squared position error and NEES at every step.

    ``robot_vars`` maps each robot to its variables; the centralized result is
    evaluated on each robot's variables (its marginal over them).
    """
    out = {}
    for robot, variables in robot_vars.items():
        src = CENTRAL if CENTRAL in res.means else robot
        for v in variables:
            mu = res.means[src][v]
            cov = res.covs[src][v]
            truth = rec.truth[v][1:]
            e = truth - mu
            for i in sc.dynamics[v].angle_indices:
                e[:, i] = np.mod(e[:, i] + np.pi, 2 * np.pi) - np.pi
            pos = list(sc.position_indices.get(v, range(v.dim)))
            out[(robot, v.name)] = {
                "sq_pos": np.sum(e[:, pos] ** 2, axis=1),
                "nees": nees(e, cov),
                "dim": v.dim,
            }
            if sc.dynamics[v].angle_indices:
                out[(robot, v.name)]["sq_angle"] = np.sum(e[:, list(sc.dynamics[v].angle_indices)] ** 2, axis=1)
    return out


def run_once(sc, seed, rules, success_prob=None, conservative=None, ci_criterion=None, steps=None):
    """Simulate run ``seed`` and evaluate every rule on it; returns plain arrays (picklable)."""
    rec = simulate(sc, seed, steps=steps)
    robot_vars = {r: list(rb.variables) for r, rb in sc.robots.items()}
    out = {}
    for rule in rules:
        res = run_rule(sc, rec, rule) if rule == CENTRAL else run_rule(
            sc, rec, rule, success_prob=success_prob, conservative=conservative, ci_criterion=ci_criterion)
        entry = {"errors": error_series(sc, rec, res, robot_vars)}
        if rule == CENTRAL:
            entry["step_time"] = {CENTRAL: res.step_time[CENTRAL]}
        else:
            entry["lam"] = {r: res.lam[r] for r in res.lam}
            entry["omega"] = {r: {nb: w for nb, w in res.omega[r].items()} for r in res.omega}
            entry["floats_sent"] = dict(res.floats_sent)
            entry["messages_sent"] = dict(res.messages_sent)
            entry["step_time"] = dict(res.step_time)
            entry["diagnostics"] = res.diagnostics
        out[rule] = entry
    return out


def aggregate(sc, runs, alpha=0.05):
    """Summarize a list of :func:`run_once` outputs.

    Returns ``{rule: {"robots": {robot: {...}}, "variables": {(robot, var): {...}}}}`` with
    RMSE mean/std over runs (per run: RMSE over steps), NEES figures and costs.
    """
    N = len(runs)
    rules = list(runs[0])
    summary = {}
    for rule in rules:
        keys = list(runs[0][rule]["errors"])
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
            if tk:
                per_run = np.sqrt(sq.mean(axis=(1, 2)))
                rr["target_rmse_mean"] = float(per_run.mean())
                rr["target_rmse_std"] = float(per_run.std())
                # robot-level NEES over the robot's whole state (sum of per-variable NEES is
                # exact only for block-diagonal covariance; report per-variable instead)
            if rule != CENTRAL:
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
            else:
                st = np.concatenate([run[rule]["step_time"][CENTRAL] for run in runs])
            rr["step_time_median"] = float(np.median(st))
            rr["step_time_p95"] = float(np.percentile(st, 95))
            robots[robot] = rr
        summary[rule] = {"variables": per_var, "robots": robots}
    return summary
