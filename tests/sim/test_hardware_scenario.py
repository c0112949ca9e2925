"""Hardware scenario (2 robots, 5 targets, one shared target, bias states; different true
biases per robot) against an independently coded centralized Kalman filter and isolated
Kalman filters run on the same measurements, over seeded runs.

The oracles below are written in covariance form from the raw YAML values (dt, Q, R,
priors); they share nothing with the engine but the simulated measurement values.
"""
import os

import numpy as np
import pytest
from scipy.stats import chi2

from fgddf_ros.sim.team import run_centralized, run_team
from fgddf_ros.scenario.loader import load_scenario
from fgddf_ros.sim.recording import simulate

from oracles import OracleKF
from conftest import CONFIG

HW = os.path.join(CONFIG, "hardware_2r5t.yaml")
RUNS, STEPS = 20, 200


def oracle_runs(sc, rec):
    raw = sc.raw
    gnames = list(raw["variables"])
    cen = OracleKF(raw, gnames)
    iso = {r: OracleKF(raw, raw["robots"][r]["variables"]) for r in raw["robots"]}
    out_c = {n: [] for n in gnames}
    out_i = {r: {n: [] for n in raw["robots"][r]["variables"]} for r in raw["robots"]}
    for k in range(rec.steps):
        cen.predict()
        for r, f in iso.items():
            f.predict()
            for sensor, m in zip(raw["robots"][r]["sensors"], rec.measurements[r][k]):
                f.update(sensor, m.value)
                cen.update(sensor, m.value)
        for n in gnames:
            out_c[n].append(cen.get(n))
        for r, f in iso.items():
            for n in out_i[r]:
                out_i[r][n].append(f.get(n))
    return out_c, out_i


def errors(sc, rec, name, series):
    v = sc.variable(name)
    pos = list(sc.specs[v].position)
    mu = np.array([m for m, _ in series])
    cov = np.array([c for _, c in series])
    e = rec.truth[v][1:] - mu
    sq = np.sum(e[:, pos] ** 2, axis=1)
    nees = np.einsum("ki,ki->k", e, np.linalg.solve(cov, e[..., None])[..., 0])
    return sq, nees


@pytest.fixture(scope="module")
def study():
    sc = load_scenario(HW)
    data = {"central": {}, "isolated": {}, "hs_cf": {}, "hs_ci": {}, "hs_ici": {}, "hs_ici_trace": {}}
    for seed in range(RUNS):
        rec = simulate(sc, seed, steps=STEPS)
        oc, oi = oracle_runs(sc, rec)
        eng_c = run_centralized(sc, rec)
        # the engine's own centralized estimator matches the oracle (sanity of the oracle)
        for name in ("T3", "S2"):
            v = sc.variable(name)
            np.testing.assert_allclose(eng_c.means["centralized"][v][-1], oc[name][-1][0], atol=1e-7)
            np.testing.assert_allclose(eng_c.covs["centralized"][v][-1], oc[name][-1][1], atol=1e-7)
        teams = {rule: run_team(sc, rec, rule=rule) for rule in ("hs_cf", "hs_ci", "hs_ici")}
        teams["hs_ici_trace"] = run_team(sc, rec, rule="hs_ici", ci_criterion="trace")
        for r, robot in sc.robots.items():
            for v in robot.variables:
                key = (r, v.name)
                data["central"].setdefault(key, []).append(errors(sc, rec, v.name, oc[v.name]))
                data["isolated"].setdefault(key, []).append(errors(sc, rec, v.name, oi[r][v.name]))
                for rule, res in teams.items():
                    series = list(zip(res.means[r][v], res.covs[r][v]))
                    data[rule].setdefault(key, []).append(errors(sc, rec, v.name, series))
    stats = {}
    for src, d in data.items():
        for key, runs in d.items():
            sq = np.array([s for s, _ in runs])
            ne = np.array([n for _, n in runs])
            stats[(src,) + key] = (float(np.sqrt(sq.mean())), ne)
    return sc, stats


def test_hs_cf_no_state_worse_than_isolated(study):
    sc, st = study
    for r, robot in sc.robots.items():
        for v in robot.variables:
            assert st[("hs_cf", r, v.name)][0] <= st[("isolated", r, v.name)][0], (r, v.name)


def test_hs_cf_shared_target_within_5_percent_of_centralized(study):
    sc, st = study
    for r in sc.robots:
        ratio = st[("hs_cf", r, "T3")][0] / st[("central", r, "T3")][0]
        assert ratio <= 1.05, (r, ratio)
        # and the shared target gains clearly over a robot that never communicates
        assert st[("hs_cf", r, "T3")][0] < 0.9 * st[("isolated", r, "T3")][0]


@pytest.mark.parametrize("rule", ["hs_cf", "hs_ci", "hs_ici"])
def test_nees_never_overconfident(study, rule):
    sc, st = study
    for r, robot in sc.robots.items():
        for v in robot.variables:
            ne = st[(rule, r, v.name)][1]             # (runs, steps)
            n = v.dim
            # overall mean NEES within the upper chi-square bound of all samples
            hi_all = chi2.ppf(0.975, ne.size * n) / ne.size
            assert ne.mean() <= hi_all, (rule, r, v.name, ne.mean())
            # and the runs-averaged NEES below its upper bound at >= 95 % of the steps
            hi = chi2.ppf(0.975, RUNS * n) / RUNS
            assert np.mean(ne.mean(axis=0) <= hi) >= 0.95, (rule, r, v.name)


def test_hs_ci_shared_target_better_than_isolated(study):
    sc, st = study
    for r in sc.robots:
        assert st[("hs_ci", r, "T3")][0] < st[("isolated", r, "T3")][0]


def test_hs_ici_shared_target_tighter_than_hs_ci_and_within_5_percent_of_centralized(study):
    sc, st = study
    for r in sc.robots:
        assert st[("hs_ici", r, "T3")][0] < st[("hs_ci", r, "T3")][0], r
        assert st[("hs_ici", r, "T3")][0] <= 1.05 * st[("central", r, "T3")][0], r


def test_hs_ici_with_the_trace_criterion_no_state_worse_than_isolated(study):
    """The issue's goal, met here by the trace criterion (log det leaves T4 and T5 0.1 % worse than
    isolated in this study: docs/tighter_ci.md)."""
    sc, st = study
    for r, robot in sc.robots.items():
        for v in robot.variables:
            assert st[("hs_ici_trace", r, v.name)][0] <= st[("isolated", r, v.name)][0], (r, v.name)
