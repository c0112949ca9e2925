"""Conservative filtering: the paper's uniform deflation and the conditional inflation,
checked against closed forms, brute-force eigenproblems and a centralized filter."""
import os

import numpy as np
import pytest
import scipy.linalg

from fgddf_ros.engine.conservative import ConditionalInflation, ConservativeLayout, UniformDeflation
from fgddf_ros.engine.information_filter import Prediction
from fgddf_ros.engine import Scope, Variable
from fgddf_ros.sim.team import run_centralized, run_team
from fgddf_ros.scenario.loader import load_scenario
from fgddf_ros.sim.recording import simulate

from conftest import CONFIG, random_spd

HW = os.path.join(CONFIG, "hardware_2r5t.yaml")


def test_uniform_deflation_is_conservative_and_matches_closed_form(rng):
    for _ in range(50):
        nc, nl = int(rng.integers(1, 5)), int(rng.integers(1, 6))
        S = random_spd(rng, nc + nl, cond=100)
        groups = [np.arange(nc), np.arange(nc, nc + nl)]
        Lam = np.linalg.inv(S)
        Ls = UniformDeflation.sparse_approximation(S, groups)
        lam = UniformDeflation.deflation_constant(Lam, Ls)
        assert 0.0 < lam <= 1.0 + 1e-12
        assert np.linalg.eigvalsh(Lam - lam * Ls).min() >= -1e-9
        # closed form: 1 / (1 + largest canonical correlation between the two groups)
        Wc = np.linalg.inv(np.linalg.cholesky(S[:nc, :nc]))
        Wl = np.linalg.inv(np.linalg.cholesky(S[nc:, nc:]))
        rho = np.linalg.svd(Wl @ S[nc:, :nc] @ Wc.T, compute_uv=False).max()
        assert lam == pytest.approx(1.0 / (1.0 + rho), rel=1e-8)


def _prediction(rng, n, d):
    """A random exact prediction over [D (shared, dynamic), N] with block-diagonal F and Q."""
    S0 = random_spd(rng, n, cond=50)
    F = np.eye(n)
    F[:d, :d] = np.eye(d) + 0.1 * rng.standard_normal((d, d))
    F[d:, d:] = np.eye(n - d) + 0.1 * rng.standard_normal((n - d, n - d))
    Q = np.zeros((n, n))
    Q[:d, :d] = random_spd(rng, d, scale=0.1)
    Q[d + 1:, d + 1:] = random_spd(rng, n - d - 1, scale=0.05)   # one static variable (Q = 0)
    mu0 = rng.standard_normal(n)
    return Prediction(mu0, S0, F, Q, F @ mu0, F @ S0 @ F.T + Q)


def test_conditional_inflation_keeps_the_shared_marginal_and_is_conservative(rng):
    for _ in range(30):
        d, n = 2, 7
        vs = [Variable("D", d), Variable("N1", 3), Variable("N2", 2)]
        layout = ConservativeLayout(Scope(vs), [Scope(vs[:1])], vs[:1], multiplicity=int(rng.integers(2, 5)))
        p = _prediction(rng, n, d)
        z, Lam, lam = ConditionalInflation().apply(p, layout)
        L_true = np.linalg.inv(p.cov)
        assert np.linalg.eigvalsh(L_true - Lam).min() >= -1e-9          # Lambda_cons <= Lambda
        cov = np.linalg.inv(Lam)
        np.testing.assert_allclose(cov[:d, :d], p.cov[:d, :d], atol=1e-9)   # D marginal untouched
        np.testing.assert_allclose(cov[d:, :d], p.cov[d:, :d], atol=1e-9)   # so is the cross-covariance
        np.testing.assert_allclose(np.linalg.solve(Lam, z), p.mean, atol=1e-9)  # mean preserved
        brute = scipy.linalg.eigh(Lam, L_true, eigvals_only=True).min()
        assert float(lam) == pytest.approx(brute, rel=1e-7, abs=1e-9)
        assert 0.0 < float(lam) <= 1.0


def _information_gaps(rule, conservative, steps=60, p=1.0):
    """Max generalized eigenvalue of (agent information, centralized marginal information) per step."""
    sc = load_scenario(HW)
    rec = simulate(sc, 0, steps=steps)
    cen = run_centralized(sc, rec)
    team = run_team(sc, rec, rule=rule, conservative=conservative, success_prob=p, seed=3)
    gv = sc.make_centralized().scope
    worst = np.zeros(steps)
    for r, robot in sc.robots.items():
        idx = gv.indices(team.scopes[r])
        for k in range(steps):
            S_c = cen.joint_cov["centralized"][k][np.ix_(idx, idx)]
            S_a = team.joint_cov[r][k]
            g = scipy.linalg.eigh(np.linalg.inv(S_a), np.linalg.inv(S_c), eigvals_only=True).max()
            worst[k] = max(worst[k], g)
    return worst


@pytest.mark.parametrize("rule", ["hs_cf", "hs_ci"])
def test_conditional_scheme_is_never_more_informative_than_centralized(rule):
    gaps = _information_gaps(rule, "conditional")
    assert gaps.max() <= 1.0 + 1e-9


def test_without_conservative_filtering_hs_cf_is_over_confident():
    gaps = _information_gaps("hs_cf", "none")
    assert gaps.max() > 1.01    # hidden dependencies are double counted


def test_paper_uniform_deflation_is_not_conservative_in_early_steps():
    """Characterizes the paper's scheme here (docs/theory.md §6.3): over-confident at first."""
    gaps = _information_gaps("hs_cf", "uniform")
    assert gaps[:5].max() > 1.0 + 1e-6


def test_channel_filters_agree_at_both_ends_with_drops():
    sc = load_scenario(HW)
    rec = simulate(sc, 4, steps=80)
    a, b = sc.make_agent("robot1"), sc.make_agent("robot2")
    drops = np.random.default_rng(9)
    lost = {"robot1": 0, "robot2": 0}
    for k in range(80):
        for ag, r in ((a, "robot1"), (b, "robot2")):
            ag.predict(controls=rec.controls[k])
            ag.update(rec.measurements[r][k])
        msgs = [a.outgoing("robot2"), b.outgoing("robot1")]
        for m in msgs:
            ok = bool(drops.random() < 0.5)
            lost[m.sender] += not ok
            (a if m.sender == "robot1" else b).confirm(m, ok)
            if ok:
                (b if m.sender == "robot1" else a).receive(m)
        ca, cb = a.links["robot2"].channel, b.links["robot1"].channel
        np.testing.assert_allclose(ca.Lambda, cb.Lambda, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(ca.zeta, cb.zeta, rtol=1e-12, atol=1e-12)
    assert 20 < lost["robot1"] + lost["robot2"] < 140
    assert a.diagnostics()["links"]["robot2"]["delivered"] == 80 - lost["robot1"]
    assert b.diagnostics()["links"]["robot1"]["received"] == 80 - lost["robot1"]


def test_uniform_deflation_deflates_channel_filters_by_the_same_lambda():
    sc = load_scenario(HW)
    rec = simulate(sc, 1, steps=5)
    a = sc.make_agent("robot1", conservative="uniform")
    for k in range(3):
        a.predict()
        a.update(rec.measurements["robot1"][k])
    cf = a.links["robot2"].channel.filter
    ref = type(cf)(cf.information(), cf.dynamics)
    ref.predict()
    a.predict()
    assert 0.0 < a.lam < 1.0
    np.testing.assert_allclose(cf.Lambda, a.lam * ref.Lambda, rtol=1e-12)
    np.testing.assert_allclose(cf.zeta, a.lam * ref.zeta, rtol=1e-12)
