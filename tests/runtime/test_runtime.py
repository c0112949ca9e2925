"""The fusion node's schedule without ROS (fgddf_ros.runtime.robot.RobotRuntime): steps on a
shared clock, measurement windows, early/late/stale/duplicate messages, acks, drops."""
import os

import numpy as np
import pytest

from fgddf_ros.runtime.records import MeasurementRecord
from fgddf_ros.runtime.robot import RobotRuntime
from fgddf_ros.scenario.loader import load_scenario
from fgddf_ros.sim.recording import simulate

from conftest import CONFIG

HW = os.path.join(CONFIG, "hardware_2r5t.yaml")
T0 = 1.8e9          # an epoch-sized start time, as on a robot (stamps resolve ~0.2 us there)


@pytest.fixture
def pair():
    sc = load_scenario(HW)
    kw = dict(start_time=T0, seed=5)
    return sc, RobotRuntime(sc, "robot1", **kw), RobotRuntime(sc, "robot2", **kw)


def offer(rt, sc, robot, m, stamp, seq):
    """Offer one simulated measurement ``m`` as its message fields; returns the intake's status."""
    sensor = next(s for s in sc.robots[robot].sensors if m.model in s.models)
    return rt.on_measurement(record(robot, stamp, "sim", seq, sensor.kind, [v.name for v in m.model.variables],
                                    m.value, m.model.R.ravel()))


def record(robot, stamp, source, seq, sensor, names, value, cov, landmark=-1):
    """A measurement as the node receives it (fields as on the wire)."""
    return MeasurementRecord(robot=robot, stamp=stamp, source=source, seq=seq, sensor=sensor, variables=tuple(names),
                             landmark=landmark, value=value, cov=cov)


def feed(rt, sc, rec, robot, k):
    """Queue the simulated measurements of step k, stamped at t_k (as the mocap does)."""
    for i, m in enumerate(rec.measurements[robot][k - 1]):
        assert offer(rt, sc, robot, m, rt.step_time(k), 100 * k + i) == "queued"


def test_steps_follow_the_shared_clock_and_measurement_windows(pair):
    sc, a, b = pair
    rec = simulate(sc, 1, steps=5)
    assert a.tick(T0 + 0.5 * a.dt) == ([], []) and a.agent.step == 0
    feed(a, sc, rec, "robot1", 1)
    out, acks = a.tick(a.step_time(1) + a.latency)
    assert a.agent.step == 1 and len(out) == 1 and out[0].step == 1 and acks == []
    assert [r.step for r in a.finished] == [0]
    # a measurement stamped at or before the processed step is stale, counted
    assert a.on_measurement(record("robot1", a.step_time(1), "sim", 9, "bias", ["S1"], [1.0, 2.0],
                                   np.diag([1.0, 10]).ravel())) == "stale"
    assert a.meas_counts["stale"] == 1
    # a bad covariance is rejected with its reason
    assert a.on_measurement(record("robot1", a.step_time(2), "sim", 10, "bias", ["S1"], [1.0, 2.0],
                                   [1.0, 2.0, 2.0, 1.0])).startswith("rejected")
    assert a.meas_counts["rejected:not_positive_definite"] == 1
    # three steps at once: the intermediate ones have no fusion phase
    out, _ = a.tick(a.step_time(4) + a.latency)
    assert a.agent.step == 4 and [m.step for m in out] == [4]
    assert [r.step for r in a.finished] == [0, 1, 2, 3]
    assert a.finished[1].measurements and a.finished[2].measurements == []


def exchange(sc, a, b, rec, k, deliver=True):
    feed(a, sc, rec, "robot1", k)
    feed(b, sc, rec, "robot2", k)
    now = a.step_time(k) + a.latency
    ma, _ = a.tick(now)
    mb, _ = b.tick(now)
    acks = []
    if deliver:
        acks = [b.on_fusion_message(ma[0], now), a.on_fusion_message(mb[0], now)]
        assert a.on_ack(acks[0], now) == "confirmed" and b.on_ack(acks[1], now) == "confirmed"
    return ma[0], mb[0], acks


def test_exchange_confirms_and_both_ends_use_the_same_channel_filter(pair):
    sc, a, b = pair
    rec = simulate(sc, 2, steps=6)
    for k in range(1, 6):
        ma, mb, acks = exchange(sc, a, b, rec, k)
        assert all(x.fused for x in acks)
        la, lb = a.agent.links["robot2"], b.agent.links["robot1"]
        if k == 1:   # the first exchange of a dynamic link is by CI (no common part known yet)
            assert la.channel_used is None and lb.channel_used is None
        else:
            np.testing.assert_allclose(la.channel_used[1], lb.channel_used[1], rtol=1e-12)
            np.testing.assert_allclose(la.channel_used[0], lb.channel_used[0], rtol=1e-12, atol=1e-12)
    assert a.links["robot2"]["fused"] == 5 and a.links["robot2"]["acked_fused"] == 5
    assert a.agent.links["robot2"].fused_cf == 4 and a.agent.links["robot2"].fused_ci == 1


def test_the_estimate_before_fusion_is_ready_when_the_step_is_processed(pair):
    """Phase ``local``: the step's prediction and measurements, taken at the tick, before any fusion
    message of the step arrives; the step's fused record differs from it by the neighbour's
    information and is finished only when the next step starts."""
    sc, a, b = pair
    rec = simulate(sc, 4, steps=4)
    exchange(sc, a, b, rec, 1)
    a.take_local()
    feed(a, sc, rec, "robot1", 2)
    feed(b, sc, rec, "robot2", 2)
    now = a.step_time(2) + a.latency
    ma, _ = a.tick(now)
    mb, _ = b.tick(now)
    mu_before, cov_before = a.agent.moments()      # nothing of step 2 fused yet
    (loc,) = a.take_local()
    assert loc.phase == "local" and loc.step == 2 and loc.stamp == a.step_time(2) and loc.fused == []
    assert loc.measurements == a.record.measurements and len(loc.measurements) == len(rec.measurements["robot1"][1])
    np.testing.assert_array_equal(loc.mean, mu_before)
    np.testing.assert_array_equal(loc.cov, cov_before)
    assert a.take_local() == []                   # taken once
    a.on_fusion_message(mb[0], now)
    a.tick(a.step_time(3) + a.latency)
    fused = [r for r in a.take_finished() if r.step == 2][0]
    assert fused.phase == "fused" and fused.fused
    # fusing added information: the fused covariance is below the local one (Loewner order)
    assert np.linalg.eigvalsh(loc.cov - fused.cov).min() > -1e-12
    assert np.linalg.eigvalsh(loc.cov - fused.cov).max() > 1e-6


def test_early_late_stale_and_duplicate_messages(pair):
    sc, a, b = pair
    rec = simulate(sc, 3, steps=6)
    exchange(sc, a, b, rec, 1)
    # b runs ahead: its step-2 message reaches a while a is still at step 1 -> buffered
    feed(b, sc, rec, "robot2", 2)
    mb2, _ = b.tick(b.step_time(2) + b.latency)
    assert a.on_fusion_message(mb2[0], b.step_time(2) + b.latency - 0.01) is None
    assert a.links["robot2"]["future_buffered"] == 1
    feed(a, sc, rec, "robot1", 2)
    _, acks = a.tick(a.step_time(2) + a.latency)          # fused when a reaches step 2
    assert len(acks) == 1 and acks[0].fused and acks[0].step == 2
    # the same message again is a duplicate: not fused twice, no second ack
    assert a.on_fusion_message(mb2[0], a.step_time(2) + a.latency) is None
    assert a.links["robot2"]["duplicate"] == 1 and a.links["robot2"]["fused"] == 2
    # step 3: b's message arrives after the deadline t_4 + latency - late_margin while a has not
    # yet processed step 4 -> late, not fused
    feed(a, sc, rec, "robot1", 3)
    feed(b, sc, rec, "robot2", 3)
    a.tick(a.step_time(3) + a.latency)
    mb3, _ = b.tick(b.step_time(3) + b.latency)
    ack = a.on_fusion_message(mb3[0], a.step_time(4) + a.latency - a.late_margin + 1e-3)
    assert not ack.fused and ack.reason == "late" and a.links["robot2"]["late"] == 1
    # ... and a message for a step a already left is stale
    a.tick(a.step_time(4) + a.latency)
    ack = a.on_fusion_message(mb3[0], a.step_time(4) + a.latency)
    assert not ack.fused and ack.reason == "stale"
    # an ack that comes after its sender left the step is counted, not applied
    b.tick(b.step_time(4) + b.latency)
    assert b.on_ack(ack, b.step_time(4) + b.latency) == "late" and b.links["robot1"]["late_ack"] == 1


def test_drops_are_seeded_per_link_and_happen_before_any_state_change():
    sc = load_scenario(HW)
    rec = simulate(sc, 4, steps=40)
    results = []
    for _ in range(2):
        a = RobotRuntime(sc, "robot1", start_time=T0, seed=11, success_prob=0.5)
        b = RobotRuntime(sc, "robot2", start_time=T0, seed=11, success_prob=0.5)
        decisions = []
        for k in range(1, 41):
            feed(a, sc, rec, "robot1", k)
            feed(b, sc, rec, "robot2", k)
            now = a.step_time(k) + a.latency
            ma, _ = a.tick(now)
            mb, _ = b.tick(now)
            before = a.agent.information()
            ack = a.on_fusion_message(mb[0], now)
            if not ack.fused:
                assert ack.reason == "dropped" and a.agent.information().allclose(before, atol=0, rtol=0)
            decisions.append(ack.fused)
            b.on_ack(ack, now)
            a.on_ack(b.on_fusion_message(ma[0], now), now)
        results.append(decisions)
    assert results[0] == results[1]                     # same seed, same drops
    assert 10 < sum(results[0]) < 30
    assert a.links["robot2"]["dropped"] == 40 - sum(results[0])


def test_a_compromised_teammate_is_rejected_as_inconsistent_and_changes_nothing():
    """An authenticated, well-formed message whose T3 is confident and 3 m off (a compromised
    robot2) fails the track-to-track chi-square test against robot1's own T3 estimate: counted
    ``inconsistent``, acked as not fused, the estimate unchanged. The oracle: the chi-square
    statistic computed here from both estimates' moments."""
    from scipy.stats import chi2
    from fgddf_ros.engine import FusionMessage
    sc = load_scenario(HW)
    a = RobotRuntime(sc, "robot1", start_time=T0, seed=5)
    b = RobotRuntime(sc, "robot2", start_time=T0, seed=5)
    rec = simulate(sc, 7, steps=31)
    for k in range(1, 31):
        ma, mb, acks = exchange(sc, a, b, rec, k)
        assert all(x.fused for x in acks)                 # genuine traffic passes the gate
    feed(a, sc, rec, "robot1", 31)
    feed(b, sc, rec, "robot2", 31)
    now = a.step_time(31) + a.latency
    a.tick(now)
    good, _ = b.tick(now)
    T3 = sc.variable("T3")
    L = sc.ceilings([T3])[T3].at(31)   # as confident as the team can be (above it: over_ceiling)
    mu_b, _ = b.agent.estimate(T3)
    bad_mu = mu_b + np.array([3.0, 0.0, 3.0, 0.0])
    forged = FusionMessage("robot2", "robot1", 31, "hs_cf", [T3], L @ bad_mu, L,   # hs_cf sends the marginal
                           seq=good[0].seq, stamp=good[0].stamp, header=good[0].header)
    mu_a, P_a = a.agent.estimate(T3)
    d = bad_mu - mu_a
    chi = d @ np.linalg.solve(P_a + np.linalg.inv(L), d)
    assert chi > chi2.ppf(sc.integrity.consistency, 4)
    version = a.agent.filter.version
    ack = a.on_fusion_message(forged, now)
    assert not ack.fused and ack.reason == "inconsistent"
    assert a.agent.filter.version == version
    assert a.diagnostics()["links_runtime"]["robot2"]["rejected_reasons"] == {"inconsistent": 1}
    # the genuine message of the same step is still fused afterwards
    assert a.on_fusion_message(good[0], now).fused


def test_gaps_in_the_sequence_numbers_are_counted_as_missing():
    """A sender numbers its messages per link and a producer its measurements: the runtime
    counts the numbers it never saw (a message lost, or dropped by a full subscriber queue,
    which rospy does not count), and a restarted sender does not count as a gap."""
    sc = load_scenario(HW)
    a = RobotRuntime(sc, "robot1", start_time=T0, seed=5)
    b = RobotRuntime(sc, "robot2", start_time=T0, seed=5)
    rec = simulate(sc, 8, steps=8)
    for k in range(1, 8):
        feed(a, sc, rec, "robot1", k)
        feed(b, sc, rec, "robot2", k)
        now = a.step_time(k) + a.latency
        a.tick(now)
        mb, _ = b.tick(now)
        if k not in (3, 4):                      # two of robot2's messages never arrive
            a.on_fusion_message(mb[0], now)
    assert a.links["robot2"]["missing"] == 2
    # measurements: feed() numbers step k's n measurements 100 k + i, so from one step to the next
    # 100 - n numbers are skipped: 6 transitions in 7 steps
    n = len(rec.measurements["robot1"][0])
    assert a.meas_counts["missing"] == 6 * (100 - n)


def test_a_joining_robot_moved_to_a_later_start_is_the_robot_started_there():
    """start_at(k) before the first tick equals constructing the runtime with start_step=k: same
    estimates and messages after the same inputs; older queued measurements are counted stale."""
    from fgddf_ros.engine.errors import PhaseError
    sc = load_scenario(HW)
    rec = simulate(sc, 3, steps=12)
    moved = RobotRuntime(sc, "robot1", start_time=T0, seed=5, start_step=2)
    direct = RobotRuntime(sc, "robot1", start_time=T0, seed=5, start_step=7)
    feed(moved, sc, rec, "robot1", 5)        # arrived while the node was setting up: before the new start
    assert moved.start_at(7) == len(rec.measurements["robot1"][4])
    assert moved.meas_counts["stale"] == len(rec.measurements["robot1"][4])
    assert moved.agent.step == 7 and moved.record.step == 7
    for k in range(8, 12):
        outs = []
        for rt in (moved, direct):
            feed(rt, sc, rec, "robot1", k)
            out, _ = rt.tick(rt.step_time(k) + rt.latency)
            outs.append(out)
        assert [m.step for m in outs[0]] == [m.step for m in outs[1]] == [k]
        np.testing.assert_array_equal(outs[0][0].Lambda, outs[1][0].Lambda)
        np.testing.assert_array_equal(moved.agent.moments()[0], direct.agent.moments()[0])
    assert moved.counters.steps_without_fusion == direct.counters.steps_without_fusion == 0
    assert [r.step for r in moved.finished] == [r.step for r in direct.finished] == list(range(7, 11))
    with pytest.raises(PhaseError, match="robot1"):
        moved.start_at(20)                   # once the filter has run, the start is fixed


def _late_join_worst(solo):
    """robot2 runs from step 0; robot1 starts from its prior at step 20 and runs ``solo`` steps
    alone (messages of those steps lost both ways), then they exchange every step. Returns the
    worst direction of both robots against a covariance-form centralized oracle (tests/oracles.py)
    that takes robot1's prior at step 20 as an independent observation."""
    from scipy.linalg import eigh
    from oracles import OracleKF
    import yaml
    sc = load_scenario(HW)
    with open(HW) as f:
        raw = yaml.safe_load(f)
    J, steps = 20, 20 + solo + 15
    rec = simulate(sc, 4, steps=steps)
    rts = {"robot2": RobotRuntime(sc, "robot2", start_time=T0, incarnation=2),
           "robot1": RobotRuntime(sc, "robot1", start_time=T0, incarnation=1, start_step=J)}
    cen = OracleKF(raw, list(raw["variables"]))
    worst = 1.0
    for k in range(1, steps + 1):
        cen.predict()
        if k == J:
            for name in raw["robots"]["robot1"]["variables"]:
                cen.add_prior(raw, name)
        outs = {}
        for r, rt in rts.items():
            if rt.agent.step >= k:
                continue
            assert len(rec.measurements[r][k - 1]) == len(raw["robots"][r]["sensors"])
            for i, (m, s) in enumerate(zip(rec.measurements[r][k - 1], raw["robots"][r]["sensors"])):
                rt.queue_measurement(rt.step_time(k), "sim", 100 * k + i, m)
                cen.update(s, m.value)
            outs[r], _ = rt.tick(rt.step_time(k) + rt.latency)
        if k > J + solo and len(outs) == 2:
            for r, out in outs.items():
                for m in out:
                    rts[m.recipient].on_fusion_message(m, rts[m.recipient].step_time(k) + rts[r].latency)
        for r, rt in rts.items():
            if rt.agent.step == k and (r == "robot2" or k > J):
                mean, cov = rt.agent.moments()
                _, Pc = cen.block(list(rt.agent.scope.names))
                worst = max(worst, float(eigh(np.linalg.inv(cov), np.linalg.inv(Pc), eigvals_only=True).max()))
    return worst


def test_a_robot_that_joins_and_fuses_from_its_first_step_stays_within_the_centralized_filter():
    assert _late_join_worst(0) <= 1 + 1e-6


@pytest.mark.xfail(strict=True, reason="defect: a robot that joins a running team and runs alone for a step "
                   "before its first exchange is over-confident (1.0040 here; 1.0225 after 2 steps alone, 1.065 "
                   "after 8): its conditional of its local states formed apart from the team's "
                   "(docs/conservative.md, 'What is left'). CI of the whole joint at the first exchange "
                   "fixes one step alone, not two.")
def test_a_robot_that_joins_and_runs_alone_for_a_step_stays_within_the_centralized_filter():
    assert _late_join_worst(1) <= 1 + 1e-6


def test_the_step_of_a_stamp_is_the_first_step_that_holds_it():
    from fgddf_ros.runtime.clock import StepClock
    clock = StepClock(T0, 0.1, 0.03, 0.0)
    rng = np.random.default_rng(7)
    stamps = T0 + np.concatenate([rng.uniform(-1.0, 5.0, 200), 0.1 * np.arange(-5, 50)])   # and exact t_k
    for s in stamps:
        k = clock.step_of(s)
        assert clock.in_step(s, k) and not clock.in_step(s, k - 1), (s, k)


def _early_pair(sc, early, success_prob=1.0):
    kw = dict(start_time=T0, seed=5, sensor_min_period=0.5 * sc.dt if early else 0.0, success_prob=success_prob)
    return RobotRuntime(sc, "robot1", **kw), RobotRuntime(sc, "robot2", **kw)


def _early_pair_after_step_one(sc, rec, deliver=True):
    """An early pair that processed step 1 on time; robot1 fused robot2's step-1 message if ``deliver``."""
    a, b = _early_pair(sc, True)
    feed(a, sc, rec, "robot1", 1)
    feed(b, sc, rec, "robot2", 1)
    now = a.step_time(1) + a.latency
    a.tick(now)
    mb, _ = b.tick(now)
    if deliver:
        a.on_fusion_message(mb[0], now)
    return a, b


def test_a_step_whose_inputs_are_in_is_processed_at_once_with_the_result_of_processing_it_on_time():
    """With an early window, step k is processed as soon as every sensor's measurement of the step
    and the neighbour's step-(k-1) message are in (here 1 ms after t_k) instead of t_k + latency:
    the same estimates, local records and messages, bit for bit, as a pair that waits."""
    sc = load_scenario(HW)
    rec = simulate(sc, 6, steps=8)
    early, ontime = _early_pair(sc, True), _early_pair(sc, False)
    for k in range(1, 9):
        outs = {}
        for pair, dt_after in ((early, 1e-3), (ontime, None)):
            a, b = pair
            feed(a, sc, rec, "robot1", k)
            feed(b, sc, rec, "robot2", k)
            now = a.step_time(k) + (a.latency if dt_after is None else dt_after)
            assert a.ready(now) == b.ready(now) == (dt_after is not None and k > 1)   # step 1: no step-0 messages
            if k == 1:
                now = a.step_time(k) + a.latency
            ma, _ = a.tick(now)
            mb, _ = b.tick(now)
            assert a.agent.step == b.agent.step == k
            a.on_ack(b.on_fusion_message(ma[0], now), now)
            b.on_ack(a.on_fusion_message(mb[0], now), now)
            outs[dt_after is None] = (ma[0], mb[0], a.take_local()[0], b.take_local()[0])
            assert outs[dt_after is None][2].processed == now == a.record.processed   # when its messages went out
        for e, o in zip(outs[False][:2], outs[True][:2]):
            np.testing.assert_array_equal(e.Lambda, o.Lambda)
            np.testing.assert_array_equal(e.zeta, o.zeta)
        for e, o in zip(outs[False][2:], outs[True][2:]):
            np.testing.assert_array_equal(e.mean, o.mean)
            np.testing.assert_array_equal(e.cov, o.cov)
            assert e.measurements == o.measurements and e.measurements
    for (x, y) in zip(early, ontime):
        np.testing.assert_array_equal(x.agent.moments()[1], y.agent.moments()[1])
        assert x.early_steps == 7 and y.early_steps == 0
        assert x.diagnostics()["early_steps"] == 7


@pytest.mark.parametrize("missing", ["sensor", "message", "old_stamp", "window_edge", "before_t_k"])
def test_a_step_waits_for_its_time_while_an_input_may_still_come(missing):
    """Not ready: a sensor has no measurement in the step yet; the neighbour's step-(k-1) message
    is not in; the sensor's only measurement is older than the window (another one may follow
    within the step), or stamped on its edge t_k - window (a 100 Hz mocap under the Vicon node's
    0.5 dt rate limit: the next one is stamped t_k); or t_k has not come. The step is then processed at t_k + latency."""
    sc = load_scenario(HW)
    rec = simulate(sc, 7, steps=3)
    a, b = _early_pair_after_step_one(sc, rec, deliver=missing != "message")
    t2 = a.step_time(2)
    for i, m in enumerate(rec.measurements["robot1"][1]):
        if missing == "sensor" and i == 0:
            continue
        t = t2 - (0.6 * a.dt if missing == "old_stamp" and i == 0 else 0.0) \
            - (a.settings.sensor_min_period - 1e-6 if missing == "window_edge" else 0.0)   # ns stamps: within 1 us of it
        assert offer(a, sc, "robot1", m, t, 200 + i) == "queued"
    now = t2 - 1e-3 if missing == "before_t_k" else t2 + 1e-3
    assert not a.ready(now)
    assert a.tick(now) == ([], []) and a.agent.step == 1
    if missing == "before_t_k":
        assert a.ready(t2 + 1e-3)        # complete once t_2 has come
    out, _ = a.tick(t2 + a.latency)      # on time: processed with what is in
    assert a.agent.step == 2 and out[0].step == 2 and a.early_steps == 0
    n = len(rec.measurements["robot1"][1])
    assert len(a.record.measurements) == (n - 1 if missing == "sensor" else n)


def test_a_dropped_neighbour_message_counts_as_in_for_processing_early():
    """The link's drop draw is the message's outcome: nothing more can come for its step."""
    sc = load_scenario(HW)
    rec = simulate(sc, 8, steps=30)
    a, b = _early_pair(sc, True, success_prob=0.5)
    for k in range(1, 31):
        feed(a, sc, rec, "robot1", k)
        feed(b, sc, rec, "robot2", k)
        now = a.step_time(k) + (a.latency if k == 1 else 1e-3)
        ma, _ = a.tick(now)
        mb, _ = b.tick(now)
        assert a.agent.step == k and b.agent.step == k
        a.on_fusion_message(mb[0], now)
        b.on_fusion_message(ma[0], now)
    assert a.links["robot2"]["dropped"] > 5 and a.early_steps == b.early_steps == 29


def test_the_last_sensor_of_a_step_makes_it_ready():
    """The completeness check follows each queued measurement (it is cached per step)."""
    sc = load_scenario(HW)
    rec = simulate(sc, 9, steps=3)
    a, b = _early_pair_after_step_one(sc, rec)
    t2 = a.step_time(2)
    ms = rec.measurements["robot1"][1]
    for i, m in enumerate(ms):
        assert not a.ready(t2 + 1e-3)
        assert offer(a, sc, "robot1", m, t2 - 0.1 * a.dt, 300 + i) == "queued"
    assert a.ready(t2 + 1e-3)
    a.tick(t2 + 1e-3)
    assert a.agent.step == 2 and a.early_steps == 1 and len(a.record.measurements) == len(ms)
    assert not a.ready(a.step_time(3) + 1e-3)      # a new step: none of its inputs in yet (measurements, message)


def test_a_sensor_silent_for_ten_steps_is_no_longer_waited_for():
    """A target out of the motion capture's view: its sensor sends nothing. For SILENT_STEPS steps
    the robot still waits for it (t_k + latency), then processes without it as soon as the others
    are in; the first measurement after the silence is waited for again."""
    from fgddf_ros.runtime.intake import SILENT_STEPS
    sc = load_scenario(HW)
    n = SILENT_STEPS + 4
    rec = simulate(sc, 10, steps=n + 1)
    a, b = _early_pair(sc, True)
    silent = rec.measurements["robot1"][0][0].model      # robot1's first sensor goes silent from step 2

    def feed_a(k, with_silent):
        for i, m in enumerate(rec.measurements["robot1"][k - 1]):
            if m.model is silent and not with_silent:
                continue
            assert offer(a, sc, "robot1", m, a.step_time(k), 100 * k + i) == "queued"
    early = []
    for k in range(1, n + 1):
        feed_a(k, k == 1 or k == n)
        feed(b, sc, rec, "robot2", k)
        now = a.step_time(k) + 1e-3
        early.append(a.ready(now))
        now = now if early[-1] else a.step_time(k) + a.latency
        ma, _ = a.tick(now)
        mb, _ = b.tick(now)
        assert a.agent.step == k
        a.on_fusion_message(mb[0], now)
        b.on_fusion_message(ma[0], now)
    # step 1: no step-0 messages; steps 2 .. 1 + SILENT_STEPS: the sensor last heard at step 1 is waited for
    assert early[:SILENT_STEPS + 1] == [False] * (SILENT_STEPS + 1)
    assert all(early[SILENT_STEPS + 1:-1]) and early[-1]        # the last step: all sensors in again
    # ... and once it is heard again (step n), it is waited for again: step n + 1 without it is not ready
    feed_a(n + 1, False)
    assert a.protocol.heard_all(n) and not a.ready(a.step_time(n + 1) + 1e-3)


@pytest.mark.parametrize("missing", [None, "message", "ack"])
def test_the_fused_estimate_is_finished_once_every_message_and_ack_of_the_step_is_in(missing):
    """With early processing the fusion window of step k closes as soon as the neighbour's step-k
    message was fused and the own one acked: the fused record is finished then, equal to the one a
    pair that waits finishes at step k+1; without the message or the ack it waits for step k+1."""
    sc = load_scenario(HW)
    rec = simulate(sc, 11, steps=4)
    pairs = _early_pair(sc, True), _early_pair(sc, False)
    got = []
    for (a, b) in pairs:
        for k in (1, 2):
            feed(a, sc, rec, "robot1", k)
            feed(b, sc, rec, "robot2", k)
            now = a.step_time(k) + a.latency
            ma, _ = a.tick(now)
            mb, _ = b.tick(now)
            a.take_finished()
            ack_b = b.on_fusion_message(ma[0], now)
            if k == 1 or missing != "message":
                ack_a = a.on_fusion_message(mb[0], now)
                b.on_ack(ack_a, now)
            if k == 1 or missing != "ack":
                a.on_ack(ack_b, now)
        got.append(a.take_finished())
        feed(a, sc, rec, "robot1", 3)
        a.tick(a.step_time(3) + a.latency)
        got.append(a.take_finished())
    early_now, early_next, ontime_now, ontime_next = got
    assert ontime_now == [] and [r.step for r in ontime_next] == [2]
    if missing:
        assert early_now == [] and [r.step for r in early_next] == [2]
        return
    assert [r.step for r in early_now] == [2] and early_next == []
    e, o = early_now[0], ontime_next[0]
    np.testing.assert_array_equal(e.mean, o.mean)
    np.testing.assert_array_equal(e.cov, o.cov)
    assert e.fused == o.fused == [("robot2", 2)] and e.confirmed == o.confirmed and e.sent == o.sent


def test_after_a_stall_the_catch_up_waits_for_every_sensor_heard_before_it():
    """A stall of 6 steps: the steps due are caught up only once every sensor heard before the
    stall has delivered up to the last of them, the producer's bodies one after the other; a
    sensor silent for SILENT_STEPS before the stall is not waited for, one that fell silent
    during a second stall only once it counts as idle (``idle_before``)."""
    import time
    from fgddf_ros.runtime.intake import SILENT_STEPS
    sc = load_scenario(HW)
    rec = simulate(sc, 11, steps=SILENT_STEPS + 20)
    a = RobotRuntime(sc, "robot1", start_time=T0, seed=5, sensor_min_period=0.5 * sc.dt)
    silent = rec.measurements["robot1"][0][0].model      # heard at step 1 only
    k0 = SILENT_STEPS + 3
    for k in range(1, k0 + 1):
        for i, m in enumerate(rec.measurements["robot1"][k - 1]):
            if m.model is not silent or k == 1:
                assert offer(a, sc, "robot1", m, a.step_time(k), 100 * k + i) == "queued"
        a.tick(a.step_time(k) + a.latency)
    assert a.agent.step == k0
    others = [m.model for m in rec.measurements["robot1"][0] if m.model is not silent]
    assert len(others) >= 2

    def backlog(models, k_from, k_to, seq0):
        """The producer's queue, body by body: each sensor's stamps in order."""
        for j, model in enumerate(models):
            for k in range(k_from, k_to + 1):
                yield j, k, next(x for x in rec.measurements["robot1"][k - 1] if x.model is model), seq0 + 100 * k + j

    due = k0 + 6
    now = a.step_time(due) + a.latency
    for j, k, m, seq in backlog(others, k0 + 1, due, 10000):
        assert not a.caught_up(now)
        assert offer(a, sc, "robot1", m, a.step_time(k), seq) == "queued"
    assert a.caught_up(now)                   # the sensor silent before the stall is not waited for
    a.tick(now)
    assert a.agent.step == due and a.counters.steps_without_fusion == 5
    assert len(a.record.measurements) == len(others)
    # a second stall, in which one more sensor falls silent: waited for until it counts as idle
    k1, due = due, due + 4
    now = a.step_time(due) + a.latency
    t_before = time.monotonic()
    for j, k, m, seq in backlog(others[1:], k1 + 1, due, 20000):
        assert offer(a, sc, "robot1", m, a.step_time(k), seq) == "queued"
    assert not a.caught_up(now) and not a.caught_up(now, idle_before=t_before - 1.0)
    assert a.caught_up(now, idle_before=t_before)   # its last measurement came before the second stall
    a.tick(now)
    assert a.agent.step == due and a.counters.steps_without_fusion == 5 + 3
    assert len(a.record.measurements) == len(others) - 1


def test_a_fusion_the_engine_undoes_is_no_longer_counted_or_recorded_as_fused():
    """hardware_4r7t, robot1 <- robot2 at step 3: the engine undoes the fusion when it settles
    (replay and union rule both invalid, forced); the runtime then counts it ``undone`` instead
    of ``fused``, the engine's store as a rejection, and the step's record does not list it."""
    from fgddf_ros.engine.errors import NotPositiveDefiniteError
    sc = load_scenario(os.path.join(CONFIG, "hardware_4r7t.yaml"))
    rec = simulate(sc, 3, steps=5)
    rts = {r: RobotRuntime(sc, r, start_time=T0, seed=5) for r in sc.robots}
    k_bad, finished = 3, []

    def fail(pads):
        raise NotPositiveDefiniteError("test: replay")

    for k in range(1, 5):
        now = rts["robot1"].step_time(k) + rts["robot1"].latency
        out = []
        for r, rt in rts.items():
            feed(rt, sc, rec, r, k)
            msgs, _ = rt.tick(now)
            out += msgs
        for msg in out:
            rt = rts[msg.recipient]
            ack = rt.on_fusion_message(msg, now)
            assert ack is not None and ack.fused
            if k == k_bad and (msg.sender, msg.recipient) == ("robot2", "robot1"):
                a = rt.agent
                (link, pad, alt, fac), = a._record.pending
                a._record.pending[0] = (link, pad, (alt[0], alt[1] - 1e6 * np.eye(alt[1].shape[0])), fac)
                a._replayed = fail
        finished += rts["robot1"].take_finished()
    r1 = rts["robot1"]
    r1.flush()
    finished += r1.take_finished()
    c = r1.links["robot2"]
    assert c["undone"] == 1 and c["fused"] == 4 - 1, c
    assert r1.agent.links["robot2"].rejected["not_positive_definite"] == 1
    by_step = {e.step: e for e in finished}
    assert [s for s, _ in by_step[k_bad].fused] == []
    assert [s for s, _ in by_step[k_bad + 1].fused] == ["robot2"]
