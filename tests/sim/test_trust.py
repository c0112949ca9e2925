"""Bounded trust in neighbours and lock-in recovery (fgddf_ros.engine.trust, Agent.receive,
Agent.gate_measurements): oracles are a covariance-form Kalman filter of the whole team
(tests/oracles.py) and, for the faults, the same team without the fault on the same inputs."""
import copy
import os

import numpy as np
import pytest

from fgddf_ros.engine import FusionMessage, MessageError
from fgddf_ros.engine.trust import InformationCeiling, LinkTrust, TrustSettings
from fgddf_ros.scenario.loader import load_scenario
from fgddf_ros.sim.faults import believing_r_over, biased_sensor, forger, misconfigured, position_errors
from fgddf_ros.sim.recording import simulate
from fgddf_ros.sim.team import run_team
from conftest import CONFIG
from oracles import OracleKF

GATES = dict(rule="hs_cf", nis=0.999999, consistency=0.999999)


@pytest.fixture(scope="module")
def sc():
    return load_scenario(os.path.join(CONFIG, "hardware_2r5t.yaml"))


def test_ceiling_is_the_riccati_recursion_of_a_covariance_form_filter():
    """Y_k against P_k of a Joseph-form Kalman filter with the same F, Q, prior and sensors."""
    dt = 0.1
    F = np.array([[1, dt, 0, 0], [0, 1, 0, 0], [0, 0, 1, dt], [0, 0, 0, 1]], float)
    Q = 0.08 * np.eye(4)
    H = np.array([[1, 0, 0, 0], [0, 0, 1, 0]], float)
    Rs = [np.diag([1.0, 10.0]), np.diag([3.0, 3.0])]
    S = sum(H.T.dot(np.linalg.inv(R)).dot(H) for R in Rs)
    c = InformationCeiling(F, Q, np.eye(4) / 100.0, S)
    P = 100.0 * np.eye(4)
    for k in range(1, 200):
        P = F.dot(P).dot(F.T) + Q
        for R in Rs:
            K = P.dot(H.T).dot(np.linalg.inv(H.dot(P).dot(H.T) + R))
            A = np.eye(4) - K.dot(H)
            P = A.dot(P).dot(A.T) + K.dot(R).dot(K.T)
        np.testing.assert_allclose(c.at(k), np.linalg.inv(P), rtol=1e-8, atol=1e-10)
    static = InformationCeiling(np.eye(2), np.zeros((2, 2)), np.eye(2), 2 * np.eye(2), static=True)
    np.testing.assert_allclose(static.at(7), 15 * np.eye(2))


def test_no_centralized_filter_of_the_team_knows_more_than_the_ceiling(sc):
    """The whole team's covariance-form filter (every sensor, biases estimated) on T3, each step:
    its information is below the ceiling (largest generalized eigenvalue at most 1), and the
    ceiling with one measurement per sensor and step is within a factor of it."""
    raw = sc.raw
    names = ["T1", "T2", "T3", "T4", "T5", "S1", "S2"]
    kf = OracleKF(raw, names)
    T3 = sc.variable("T3")
    one = copy.copy(sc)
    one.integrity = type(sc.integrity)(**dict(sc.integrity.__dict__, ceiling_rate=1.0))
    one.__dict__.pop("_ceilings", None)
    ceiling = one.ceilings([T3])[T3]
    rec = simulate(sc, 3, steps=80)
    worst = 0.0
    for k in range(80):
        kf.predict()
        for r, robot in raw["robots"].items():
            for s, m in zip(robot["sensors"], rec.measurements[r][k]):
                kf.update(s, m.value)
        _, P = kf.get("T3")
        x = ceiling.excess(np.linalg.inv(P), k + 1)
        worst = max(worst, x)
        assert x <= 1.0 + 1e-9, (k, x)
    assert worst > 0.3   # the ceiling is a bound, not a vacuous one


def _forged(sc, agent, sigma, offset=3.0):
    T3 = sc.variable("T3")
    mu, _ = agent.estimate("T3")
    mu = mu.copy()
    mu[0] += offset
    L = np.eye(4) / sigma ** 2
    return FusionMessage("robot1", "robot2", agent.step, agent.rule.name, (T3,), L.dot(mu), L, seq=99)


def test_a_message_above_the_ceiling_is_rejected_counted_and_changes_nothing(sc):
    b = sc.make_agent("robot2")
    rec = simulate(sc, 0, steps=3)
    for k in range(3):
        b.predict()
        b.update(rec.measurements["robot2"][k])
    before = b.information()
    with pytest.raises(MessageError) as e:
        b.receive(_forged(sc, b, sigma=0.1, offset=0.0))
    assert e.value.reason == "over_ceiling"
    assert b.links["robot1"].rejected["over_ceiling"] == 1
    assert b.information().allclose(before, atol=0, rtol=0)
    assert b.diagnostics()["trust"]["links"]["robot1"]["failures"]["over_ceiling"] == 1


def test_link_trust_quarantines_after_repeated_failures_and_lets_the_neighbour_back():
    t = LinkTrust(TrustSettings(failures=3, window=10, quarantine_steps=5))
    assert not t.fail(1, "inconsistent") and not t.fail(5, "over_ceiling")
    assert not t.fail(12, "inconsistent")          # the first failure left the window
    assert t.fail(13, "inconsistent_window")       # 5, 12, 13: three within 10 steps
    assert [t.quarantined(k) for k in (13, 17, 18)] == [True, True, False]
    assert t.quarantines == 1 and t.reason == "inconsistent_window"


def test_the_window_test_sees_what_each_message_hides():
    """Ten messages each below the per-message quantile chi2_4(1-1e-6) = 33.4, together far above
    chi2_40(1-1e-6) = 96.8 (closed forms from scipy's chi2)."""
    from scipy.stats import chi2
    t = LinkTrust(TrustSettings(consistency_window=10))
    q = lambda n: chi2.ppf(0.999999, n)
    verdicts = []
    for _ in range(10):
        ok = t.window_ok(25.0, 4, q)
        verdicts.append(ok)
        if ok:
            t.accept(25.0, 4)
    assert 25.0 < q(4) and verdicts[0] and not all(verdicts)
    first_bad = verdicts.index(False)
    assert 25.0 * (first_bad + 1) > q(4 * (first_bad + 1)) and 25.0 * first_bad <= q(4 * first_bad)


A0, A1, STEPS = 100, 200, 320   # a 10 s fault from 10 s on


def _errors(sc, res, rec, robot):
    return position_errors(sc, res, rec, robot, "T3")


def _forger(sc, sigma):
    return forger(sc, "robot1", "robot2", "T3", range(A0, A1), offset=3.0, sigma=sigma)


@pytest.mark.parametrize("seed", [5, 6])
def test_a_key_holding_forger_costs_a_bounded_error_for_a_bounded_time(sc, seed):
    """One confident (sigma 0.1 m) message per step as robot1, 3 m off robot2's estimate, for 10 s;
    the reference is the same team on the same data without the forger. Without the trust checks
    robot2 is dragged off for good (the old behaviour, asserted so the test can fail)."""
    rec = simulate(sc, seed, steps=STEPS)
    clean = run_team(sc, rec, trust=True, **GATES)
    hit = run_team(sc, rec, trust=True, forge=_forger(sc, 0.1), **GATES)
    old = run_team(sc, rec, forge=_forger(sc, 0.1), **GATES)
    ec, eh, eo = (_errors(sc, r, rec, "robot2") for r in (clean, hit, old))
    assert eo[A0:A1].max() > 3.0 * ec[A0:A1].max()            # the bound below fails without the checks
    assert eh[A0:A1].max() <= 3.0 * ec[A0:A1].max()
    assert eh[A1 + 50:].max() <= 1.5 * ec[A1 + 50:].max()      # back within 5 s
    ec1, eh1 = _errors(sc, clean, rec, "robot1"), _errors(sc, hit, rec, "robot1")
    assert eh1[A0:].max() <= 3.0 * ec1[A0:].max()             # no spread back over the link
    t = hit.diagnostics["robot2"]["trust"]["links"]["robot1"]
    assert t["quarantines"] >= 1 and t["failures"]["over_ceiling"] >= 3
    assert clean.diagnostics["robot2"]["trust"]["links"]["robot1"]["quarantines"] == 0


@pytest.mark.parametrize("offset", [3.0, 10.0])
def test_a_teammate_with_a_biased_sensor_costs_a_bounded_error_and_recovers(sc, offset):
    """robot1's own T3 measurements offset by ``offset`` m for 10 s, paired with the clean run."""
    rec = simulate(sc, 7, steps=STEPS)
    clean = run_team(sc, rec, trust=True, **GATES)
    hit = run_team(sc, biased_sensor(rec, "robot1", sc.variable("T3"), [offset, 0.0], range(A0, A1)), trust=True,
                   **GATES)
    ec, eh = _errors(sc, clean, rec, "robot2"), _errors(sc, hit, rec, "robot2")
    assert eh[A0:A1].max() <= 3.0 * ec[A0:A1].max()
    assert eh[A1 + 50:].max() <= 1.5 * ec[A1 + 50:].max()
    ec1, eh1 = _errors(sc, clean, rec, "robot1"), _errors(sc, hit, rec, "robot1")
    assert eh1[A1 + 100:].max() <= 1.5 * ec1[A1 + 100:].max()   # the faulty robot back within 10 s


def test_lock_in_is_detected_and_the_variable_re_acquired_from_own_data(sc):
    """robot2 alone, its T3 estimate moved 30 m off and made confident (as a forgery would): its
    own measurements are gated, the lock-in re-initialises T3, and the error returns to the
    clean run's."""
    rec = simulate(sc, 8, steps=150)
    T3 = sc.variable("T3")

    def run(corrupt):
        b = sc.make_agent("robot2", rule="isolated", trust=True)
        errs = []
        for k in range(150):
            b.predict()
            if corrupt and k == 40:
                z, L = b.filter.zeta.copy(), b.filter.Lambda.copy()
                sl = b.scope.slice(T3)
                mu = np.linalg.solve(L, z)
                mu[sl.start] += 30.0
                L[sl, sl] += 1e4 * np.eye(4)
                b.filter.set_information(L.dot(mu), L)
            b.update(b.gate_measurements(rec.measurements["robot2"][k], 0.999999))
            m, _ = b.estimate(T3)
            errs.append(np.hypot(m[0] - rec.truth[T3][k + 1][0], m[2] - rec.truth[T3][k + 1][2]))
        return np.array(errs), b
    ec, _ = run(False)
    eh, b = run(True)
    assert eh[41] > 20                       # corrupted, and its measurements gated ...
    assert b.reinitializations == 1 and b.reinitialized[0][1] == ("T3",)
    assert 41 <= b.reinitialized[0][0] <= 41 + 10
    assert eh[80:].max() <= 1.5 * ec[80:].max()   # ... re-acquired within 3 s of the lock-in


def test_a_misconfigured_teammate_is_bounded(sc):
    """robot1's config gives its sensors an R 100 times too small (true noise: the scenario's).
    Without the checks robot2's T3 NEES is far above its dimension; with them it stays below twice
    the dimension, its messages are rejected (over the ceiling, inconsistent) and it is quarantined."""
    rec = simulate(sc, 9, steps=300)
    bad = misconfigured(rec, "robot1", 100.0)
    T3 = sc.variable("T3")

    def nees(res):
        mu, P, tr = res.means["robot2"][T3], res.covs["robot2"][T3], rec.truth[T3][1:]
        return np.mean([(mu[k] - tr[k]).dot(np.linalg.solve(P[k], mu[k] - tr[k])) for k in range(20, 300)])
    old = run_team(sc, bad, **GATES)
    new = run_team(sc, bad, trust=True, **GATES)
    assert nees(old) > 4 * 4
    assert nees(new) <= 2 * 4
    t = new.diagnostics["robot2"]["trust"]["links"]["robot1"]
    assert t["quarantines"] >= 1 and t["failures"]["over_ceiling"] >= 1


def test_a_clean_team_never_quarantines_nor_re_initialises():
    """Clean runs with the nodes' gates at p = 1 and 0.5: no trust failure, and the estimates are
    those of the same runs without the checks (RMSE ratio 1 to 1e-12)."""
    from fgddf_ros.programs.trustbench import false_alarms
    for prob in (1.0, 0.5):
        q, r, rejected, ratio = false_alarms(os.path.join(CONFIG, "hardware_4r7t.yaml"), 2, prob, seed=40)
        assert (q, r, rejected) == (0, 0, {}) and abs(ratio - 1.0) < 1e-12, (prob, q, r, rejected, ratio)


def test_a_robot_whose_own_r_is_too_small_is_told_so_by_its_own_innovations(sc):
    """robot1 believes an R 100 times too small for its sensors (the data have the scenario's noise):
    the window test of its own normalized innovations fires; with the right R it does not."""
    rec = simulate(sc, 11, steps=60)
    conv = believing_r_over(100.0)
    verdicts = {}
    for name, wrong in (("right", False), ("wrong", True)):
        a = sc.make_agent("robot1", rule="isolated")
        fired = 0
        for k in range(60):
            a.predict()
            ms = rec.measurements["robot1"][k]
            a.update(a.gate_measurements([conv(m) for m in ms] if wrong else ms, 0.999999))
            fired += a.trust_state()["own_nis"] is not None
        verdicts[name] = fired
    assert verdicts["right"] == 0 and verdicts["wrong"] >= 30, verdicts
