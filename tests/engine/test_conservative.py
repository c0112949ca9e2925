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


def _information_gaps(rule, conservative, steps=60, p=1.0, config=None):
    """Max generalized eigenvalue of (agent information, centralized marginal information) per step."""
    sc = load_scenario(config or HW)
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


@pytest.mark.parametrize("rule", ["hs_cf", "hs_ci", "hs_ici"])
def test_conditional_scheme_is_never_more_informative_than_centralized(rule):
    gaps = _information_gaps(rule, "conditional")
    assert gaps.max() <= 1.0 + 1e-9


def test_without_conservative_filtering_hs_cf_is_over_confident():
    gaps = _information_gaps("hs_cf", "none")
    assert gaps.max() > 1.01    # hidden dependencies are double counted


def test_paper_uniform_deflation_is_conservative_but_deflates_more_than_needed():
    """Characterizes the paper's scheme (docs/conservative.md): with the first exchange by CI it is
    never more confident than the centralized filter here, but it gives up information that the
    conditional scheme keeps (its gaps stay well below 1)."""
    uni, cond = _information_gaps("hs_cf", "uniform"), _information_gaps("hs_cf", "conditional")
    assert uni.max() <= 1.0 + 1e-9
    assert uni[10:].mean() < cond[10:].mean() - 0.02


def test_both_ends_use_the_same_common_part_under_drops_and_no_acks():
    """Half the messages lost and no sender ever told (no confirm): whenever both ends fuse a
    step by the channel filter they subtract the same common part, and lost steps fall back to
    CI with a counted reason."""
    sc = load_scenario(HW)
    rec = simulate(sc, 4, steps=80)
    a, b = sc.make_agent("robot1"), sc.make_agent("robot2")
    drops = np.random.default_rng(9)
    both_cf = 0
    for k in range(80):
        for ag, r in ((a, "robot1"), (b, "robot2")):
            ag.predict(controls=rec.controls[k])
            ag.update(rec.measurements[r][k])
        msgs = [a.outgoing("robot2"), b.outgoing("robot1")]
        for m in msgs:
            if drops.random() < 0.5:
                (b if m.sender == "robot1" else a).receive(m)
        la, lb = a.links["robot2"], b.links["robot1"]
        if la.channel_used is not None and lb.channel_used is not None:
            both_cf += 1
            np.testing.assert_allclose(la.channel_used[1], lb.channel_used[1], rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(la.channel_used[0], lb.channel_used[0], rtol=1e-12, atol=1e-9)
    d = a.diagnostics()["links"]["robot2"]
    assert both_cf > 1 and d["fused_cf"] > 1 and d["fused_ci"] > 5
    assert d["fallback"]["not_exchanged"] > 0 and d["delivered"] == 0


@pytest.mark.parametrize("rule,p", [("hs_ci", 1.0), ("hs_ci", 0.5), ("hs_ici", 1.0), ("hs_ici", 0.5),
                                    ("hs_ici", 0.1)])
def test_ci_type_rules_on_a_ring_are_never_more_confident_than_centralized(rule, p):
    """A cycle (config/hardware_4r8t_ring.yaml): what goes round the ring comes back, and CI or ICI of
    the common targets stays within the centralized filter (the 20-run sweep: hs_ci 1.000000 for
    p >= 0.3 and 1.035 at p = 0.05, the open defect of docs/conservative.md; hs_ici 1.000000 at
    every p)."""
    ring = os.path.join(os.path.dirname(HW), "hardware_4r8t_ring.yaml")
    assert _information_gaps(rule, "conditional", steps=80, p=p, config=ring).max() <= 1.0 + 1e-9


@pytest.mark.parametrize("p", [0.1, 0.5])
def test_hs_cf_under_loss_is_never_more_confident_than_centralized(p):
    """Worst direction against the centralized filter with lost messages (it was 1.46-1.71 at
    p = 0.1 and 1.06 at p = 0.5 before the reconciliation)."""
    assert _information_gaps("hs_cf", "conditional", p=p).max() <= 1.0 + 1e-9


def test_uniform_deflation_deflates_the_predicted_common_part_by_the_same_lambda():
    sc = load_scenario(HW)
    rec = simulate(sc, 1, steps=5)
    a = sc.make_agent("robot1", conservative="uniform")
    for k in range(3):
        a.predict()
        a.update(rec.measurements["robot1"][k])
    a.predict()
    link = a.links["robot2"]
    assert 0.0 < a.lam < 1.0 and link.deflation == a.lam
    ref = type(link.predictor)(a.information().marginal(link.common), link.predictor.dynamics)
    z0, L0 = ref.zeta.copy(), ref.Lambda.copy()
    ref.predict()
    z, L = link.predict_common((z0, L0))
    np.testing.assert_allclose(L, a.lam * ref.Lambda, rtol=1e-12)
    np.testing.assert_allclose(z, a.lam * ref.zeta, rtol=1e-12, atol=1e-12)


def _thinned(sc, seed, steps, q):
    """A recording whose sensors each miss a measurement with probability ``q`` (seeded per robot
    and step): irregular measurement sets, as a lossy network makes them late over ROS."""
    rec = simulate(sc, seed, steps=steps)
    for i, r in enumerate(sorted(rec.measurements)):
        rec.measurements[r] = [[m for m, u in zip(ms, np.random.default_rng([100 + seed, i, k]).random(len(ms)))
                                if u >= q] for k, ms in enumerate(rec.measurements[r])]
    return rec


def _worst_on(sc, rec, rule, p, seed):
    cen = run_centralized(sc, rec)
    team = run_team(sc, rec, rule=rule, success_prob=p, seed=seed)
    gv = sc.make_centralized().scope
    worst = 0.0
    for r in sc.robots:
        idx = gv.indices(team.scopes[r])
        for k in range(rec.steps):
            S_c = cen.joint_cov["centralized"][k][np.ix_(idx, idx)]
            worst = max(worst, scipy.linalg.eigh(np.linalg.inv(team.joint_cov[r][k]), np.linalg.inv(S_c),
                                                 eigvals_only=True).max())
    return worst


def test_hs_ci_with_irregular_measurements_and_loss_stays_within_centralized():
    sc = load_scenario(HW)
    assert _worst_on(sc, _thinned(sc, 8, 5, 0.3), "hs_ci", 0.9, 8) <= 1.0 + 1e-9


def test_hs_ici_with_irregular_measurements_and_loss_stays_within_centralized():
    """Seed 8, 30 steps, half the measurements missing, p = 0.9: HS-CI reaches 1.0025 here, HS-ICI
    stays within the centralized filter."""
    sc = load_scenario(HW)
    rec = _thinned(sc, 8, 30, 0.5)
    assert _worst_on(sc, rec, "hs_ici", 0.9, 8) <= 1.0 + 1e-9
    assert _worst_on(sc, rec, "hs_ci", 0.9, 8) > 1.001    # the case is not trivially within


def test_hs_cf_with_an_ici_fallback_stays_within_centralized_where_ci_did_not(tmp_path):
    """Seed 8, 5 steps, 30 % of measurements missing, p = 0.9: with the CI fallback HS-CF reached
    1.0092 at robot2 in step 4 (the case a helper found for docs/conservative.md); with the default
    ICI fallback it stays within the centralized filter."""
    sc = load_scenario(HW)
    rec = _thinned(sc, 8, 5, 0.3)
    assert sc.fusion.cf_fallback == "ici"
    assert _worst_on(sc, rec, "hs_cf", 0.9, 8) <= 1.0 + 1e-9
    cfg = tmp_path / "ci_fallback.yaml"
    cfg.write_text(open(HW).read().replace("ci_criterion: logdet", "ci_criterion: logdet\n  cf_fallback: ci"))
    sc_ci = load_scenario(str(cfg))
    assert sc_ci.fusion.cf_fallback == "ci"
    assert _worst_on(sc_ci, rec, "hs_cf", 0.9, 8) > 1.005


@pytest.mark.xfail(strict=True, reason="open defect (docs/conservative.md, 'What is left'): after a one-sided "
                   "exchange the end that missed the message keeps a conditional predicted from its stale common "
                   "information; with irregular measurement sets no fusion of its common block is then bounded")
def test_hs_cf_with_irregular_measurements_and_loss_stays_within_centralized():
    """The worst case of a 160-case sweep (20 seeds x 30/50 % of measurements missing x p = 0.5-1;
    docs/conservative.md): seed 13, 8 steps, half the measurements missing, p = 0.5; HS-CF reaches
    1.0468 (strict xfail: when this passes, the defect is fixed)."""
    sc = load_scenario(HW)
    assert _worst_on(sc, _thinned(sc, 13, 8, 0.5), "hs_cf", 0.5, 13) <= 1.0 + 1e-9


@pytest.mark.xfail(strict=True, reason="open defect (docs/conservative.md, 'What is left'): the conditional "
                   "scheme's backward regression uses the robot's own marginal, not the team's")
def test_hs_ici_with_irregular_measurements_and_loss_stays_within_centralized_everywhere():
    """HS-ICI's worst case of the same sweep: seed 14, 10 steps, 30 % missing, p = 0.5: 1.0137."""
    sc = load_scenario(HW)
    assert _worst_on(sc, _thinned(sc, 14, 10, 0.3), "hs_ici", 0.5, 14) <= 1.0 + 1e-9


def test_a_robot_with_two_links_inflates_each_links_shared_variables_given_the_others(rng):
    """Two links with dynamic common variables D1, D2 and the rest N: the scheme adds, besides the
    block term on N given D = (D1, D2), for each link l the term (m_l - 1) F_O K_l P_e,l K_l^T F_O^T
    on the other link's variables O given D_l (docs/conservative.md, "Two links: a term per link").
    Oracle: the same formulas written here with explicit inverses."""
    vs = [Variable("D1", 2), Variable("D2", 2), Variable("N", 3)]
    n = 7
    blocks = [slice(0, 2), slice(2, 4), slice(4, 7)]
    for _ in range(20):
        S0 = random_spd(rng, n, cond=50)
        F, Q = np.zeros((n, n)), np.zeros((n, n))
        for b in blocks:
            k = b.stop - b.start
            F[b, b] = np.eye(k) + 0.1 * rng.standard_normal((k, k))
        Q[:4, :4] = scipy.linalg.block_diag(random_spd(rng, 2, scale=0.1), random_spd(rng, 2, scale=0.1))
        Q[4:, 4:] = random_spd(rng, 3, scale=0.05)
        mu0 = rng.standard_normal(n)
        pred = Prediction(mu0, S0, F, Q, F @ mu0, F @ S0 @ F.T + Q)
        m, m1, m2 = 3, 2, 2
        layout = ConservativeLayout(Scope(vs), [Scope(vs[:1]), Scope(vs[1:2])], vs[:2], multiplicity=m,
                                    link_multiplicities=[m1, m2])
        _, Lam, lam = ConditionalInflation().apply(pred, layout)
        P = pred.cov

        def term(D, O, mult):   # (mult - 1) F_O K P_e K^T F_O^T, K = S_OD S_DD^-1
            S_dd = S0[np.ix_(D, D)]
            P_e = S_dd - S_dd @ F[np.ix_(D, D)].T @ np.linalg.inv(P[np.ix_(D, D)]) @ F[np.ix_(D, D)] @ S_dd
            W = F[np.ix_(O, O)] @ S0[np.ix_(O, D)] @ np.linalg.inv(S_dd)
            out = np.zeros((n, n))
            out[np.ix_(O, O)] = (mult - 1) * W @ P_e @ W.T
            return out
        D, N, D1, D2 = np.arange(4), np.arange(4, 7), np.arange(2), np.arange(2, 4)
        expected = P + term(D, N, m) + term(D1, D2, m1) + term(D2, D1, m2)
        np.testing.assert_allclose(np.linalg.inv(Lam), expected, rtol=1e-8, atol=1e-10)
        L_true = np.linalg.inv(P)
        assert float(lam) == pytest.approx(scipy.linalg.eigh(Lam, L_true, eigvals_only=True).min(), rel=1e-7)
    one = ConservativeLayout(Scope(vs), [Scope(vs[:2])], vs[:2], multiplicity=2)
    assert one.cross == []   # one link: the block term alone, as before


def test_the_chain_under_rare_exchange_and_irregular_measurements_stays_within_centralized(monkeypatch):
    """config/hardware_4r7t.yaml: robot3 holds T4 (with robot2) and T6 (with robot4). The block term
    alone never inflates T4 given T6 or T6 given T4; with a term per link the chain stays within the
    centralized filter where it did not:
    - p = 0.05, seed 0, 200 steps: 1.011706 before, 1.000833 with the per-link terms (HS-CF, HS-ICI);
    - 30 % of the measurements missing, p = 1, seed 0, 60 steps: 1.006195 (HS-CF) and 1.002151
      (HS-ICI) before, 1.000000 with them."""
    sc = load_scenario(os.path.join(CONFIG, "hardware_4r7t.yaml"))
    rare = simulate(sc, 0, steps=200)
    thin = _thinned(sc, 0, 60, 0.3)
    new = {"rare": _worst_on(sc, rare, "hs_cf", 0.05, 0),
           "thin_cf": _worst_on(sc, thin, "hs_cf", 1.0, 0), "thin_ici": _worst_on(sc, thin, "hs_ici", 1.0, 0)}
    monkeypatch.setattr(ConditionalInflation, "_cross_term", staticmethod(lambda *a: 0.0))   # the block term only
    old = {"rare": _worst_on(sc, rare, "hs_cf", 0.05, 0),
           "thin_cf": _worst_on(sc, thin, "hs_cf", 1.0, 0), "thin_ici": _worst_on(sc, thin, "hs_ici", 1.0, 0)}
    assert new["rare"] <= 1.001 < 1.01 < old["rare"], (new, old)
    assert new["thin_cf"] <= 1 + 1e-9 and new["thin_ici"] <= 1 + 1e-9, (new, old)
    assert old["thin_cf"] > 1.005 and old["thin_ici"] > 1.002, (new, old)


def test_inner_links_of_a_chain_fuse_by_the_channel_filter_and_stay_within_centralized():
    """config/hardware_4r7t.yaml at p = 1: the links robot2-robot3 (both ends fuse another link in
    every step) used to fuse by ICI in every step. With both ends' marginals after the step in the
    messages (channel.union_parts) every link fuses by the channel filter after its first exchange,
    within the centralized filter."""
    sc = load_scenario(os.path.join(CONFIG, "hardware_4r7t.yaml"))
    rec = simulate(sc, 0, steps=60)
    team = run_team(sc, rec, rule="hs_cf", success_prob=1.0, seed=0)
    for r in sc.robots:
        for nb, d in team.diagnostics[r]["links"].items():
            assert d["fused_ci"] <= 1 and d["fused_cf"] >= 58, (r, nb, d["fused_cf"], d["fused_ci"])
    assert _worst_on(sc, rec, "hs_cf", 1.0, 0) <= 1.0 + 1e-9
