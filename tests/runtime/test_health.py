"""What a robot's status says (fgddf_ros.runtime.health), on the diagnostics of real runtimes: the
trust checks (a replayed message, a quarantined neighbour, a lock-in) and the node's status policy
(RobotHealth: a quiet link, rejections above the rate, settings that differ, a non-finite
estimate), with the thresholds as docs/ros.md "Diagnostics" states them."""
import os

import numpy as np

from fgddf_ros.engine import FusionMessage
from fgddf_ros.runtime import health
from fgddf_ros.runtime.health import LOCKIN_ERROR_SHARE, RobotHealth, trust_health
from fgddf_ros.runtime.robot import RobotRuntime
from fgddf_ros.scenario.loader import load_scenario
from fgddf_ros.sim.recording import simulate

from conftest import CONFIG

HW = os.path.join(CONFIG, "hardware_2r5t.yaml")


def _team(sc, steps):
    """robot1 and robot2 on an ideal clock for ``steps`` steps; returns them and the last messages."""
    rec = simulate(sc, 2, steps=steps)
    rts = {r: RobotRuntime(sc, r) for r in ("robot1", "robot2")}
    last = {}
    for k in range(1, steps + 1):
        out = {}
        for r, rt in rts.items():
            for m in rec.measurements[r][k - 1]:
                rt.queue_measurement(rt.step_time(k), r + "/sim", k, m)
            out[r], _ = rt.tick(rt.step_time(k) + rt.latency)
        for r, msgs in out.items():
            for m in msgs:
                rts[m.recipient].on_fusion_message(m, rts[m.recipient].step_time(k) + 0.01)
                last[m.recipient] = m
    return rts, last


def test_a_clean_team_is_ok_and_a_replayed_message_warns():
    sc = load_scenario(HW)
    rts, last = _team(sc, 20)
    state = {}
    values, errors, warnings = trust_health(rts["robot2"].diagnostics(), sc.dt, state)
    assert errors == [] and warnings == []
    assert dict(values)["robot1/quarantined"] == "no" and dict(values)["reinitializations"] == 0
    rt = rts["robot2"]
    rt.on_fusion_message(last["robot2"], rt.step_time(20) + 0.02)   # the same message again
    _, errors, warnings = trust_health(rt.diagnostics(), sc.dt, state)
    assert errors == [] and len(warnings) == 1 and warnings[0][0] == "robot1" and "1 duplicate" in warnings[0][1]
    _, _, warnings = trust_health(rt.diagnostics(), sc.dt, state)
    assert warnings == []   # per period: nothing new


def test_a_quarantined_neighbour_warns_by_name_and_a_lock_in_is_an_error():
    sc = load_scenario(HW)
    rts, last = _team(sc, 20)
    rt = rts["robot2"]
    T3 = sc.variable("T3")
    state = {}
    trust_health(rt.diagnostics(), sc.dt, state)
    rt.tick(rt.step_time(21) + rt.latency)   # step 21, nothing from robot1 yet
    for i in range(3):   # three forgeries over the ceiling (the link's trust failures)
        L = np.eye(4) * 1e4
        m = FusionMessage("robot1", "robot2", rt.agent.step, "hs_cf", (T3,), L.dot(np.zeros(4)), L, seq=100 + i)
        ack = rt.on_fusion_message(m, rt.step_time(21) + 0.02)
        assert not ack.fused and ack.reason == "over_ceiling"
    values, errors, warnings = trust_health(rt.diagnostics(), sc.dt, state)
    assert dict(values)["robot1/quarantined"] == "%.1f s" % sc.integrity.quarantine_time
    assert any(peer == "robot1" and w.startswith("robot1 quarantined for 5.0 s more after repeated over_ceiling")
               for peer, w in warnings), warnings
    assert errors == []
    # the lock-in signal: most of T3's own measurements gated in the recent steps
    mon = rt.agent.monitor
    mon.history[T3].extend([True] * 4)
    assert mon.share(T3) >= LOCKIN_ERROR_SHARE
    _, errors, _ = trust_health(rt.diagnostics(), sc.dt, state)
    assert len(errors) == 1 and "own measurements disagree with the estimate of T3" in errors[0]
    rt.agent.predict()   # the measurement phase of the next step
    rt.agent.reinitialize([T3])
    _, errors, _ = trust_health(rt.diagnostics(), sc.dt, state)
    assert any("re-initialised T3" in e for e in errors), errors


def test_the_shipped_aggregator_config_is_the_generators_and_routes_per_robot_and_link():
    """config/diagnostics_analyzers.yaml is aggregator_config(robot1..robot10); a status of each
    node of robot2 (names as diagnostic_updater writes them) goes to exactly one analyzer, under
    robot2 (the oracle: GenericAnalyzer's matching rules, tests/oracles.py)."""
    import yaml
    from fgddf_ros.runtime.health import aggregator_config
    from oracles import aggregator_leaves
    shipped = yaml.safe_load(open(os.path.join(CONFIG, "diagnostics_analyzers.yaml")))
    assert shipped == aggregator_config(["robot%d" % i for i in range(1, 11)])
    for name, leaf in [("robot2/fusion: status", "Fusion"), ("robot2/fusion: step rate", "Fusion"),
                       ("robot2/fusion: link robot1", "Links"), ("robot2/fusion: link robot10", "Links"),
                       ("robot2/vicon: measurements", "Vicon")]:
        assert aggregator_leaves(shipped, name) == ["/fgddf_ros/robot2/" + leaf], name
    assert aggregator_leaves(shipped, "robot20/fusion: status") == []


def test_the_status_policy_warns_per_link_and_per_period_and_a_non_finite_estimate_is_an_error():
    sc = load_scenario(HW)
    rts, last = _team(sc, 20)
    rt = rts["robot2"]
    h = RobotHealth(sc.dt)
    now = rt.step_time(20) + rt.latency
    r = h.report(rt.diagnostics(), now, catchups=2, catchup_ends={"caught_up": 2})
    assert (r.level, r.message) == (health.OK, "step 20")
    assert r.link("robot1") == (health.OK, "step 20", r.links["robot1"][2])
    v = dict(r.values)
    assert v["step"] == 20 and v["rule"] == rt.agent.rule.name and v["catchups"] == 2
    assert v["catchup_ends/caught_up"] == 2 and v["robot1/fused"] == 20 and v["robot1/settings_mismatch"] == "none"
    # robot1 falls silent: nothing fused for QUIET_WARN s is a WARN of the link, named
    r = h.report(rt.diagnostics(), now + health.QUIET_WARN + 0.5)
    assert r.level == health.WARN and "link robot1 fused nothing for 1.5 s" in r.message
    assert r.link("robot1")[0] == health.WARN and r.link("robot1")[1] == "link robot1 fused nothing for 1.5 s"
    # rejections: REJECTION_RATE_WARN in a period is fine, one more warns; counted per period
    h = RobotHealth(sc.dt)
    h.report(rt.diagnostics(), now)

    def reject(n):
        for i in range(n):
            m = last["robot2"]
            bad = FusionMessage(m.sender, m.recipient, 21, m.rule, m.variables, m.zeta * np.nan, m.Lambda,
                                seq=10 ** 6 + i, stamp=m.stamp)
            rt.on_fusion_message(bad, now)
    reject(health.REJECTION_RATE_WARN)
    assert h.report(rt.diagnostics(), now).level == health.OK
    reject(health.REJECTION_RATE_WARN + 1)
    r = h.report(rt.diagnostics(), now)
    assert r.link("robot1")[:2] == (health.WARN, "%d rejected from robot1" % (health.REJECTION_RATE_WARN + 1))
    assert h.report(rt.diagnostics(), now).level == health.OK   # nothing new in the next period
    # a neighbour whose team-wide settings differ, and a non-finite estimate (ERROR)
    r = h.report(rt.diagnostics(), now, peer_mismatch={"robot1": ["dt: theirs 0.2, here 0.1"]}, finite=False)
    assert r.level == health.ERROR and r.message == ("step 20: non-finite estimate; settings of robot1 differ: "
                                                     "dt: theirs 0.2, here 0.1")
    assert r.link("robot1")[0] == health.WARN and dict(r.link("robot1")[2])["robot1/settings_mismatch"] == "dt"


def test_steps_without_odometry_and_rejected_control_samples_warn_once_per_period():
    """A unicycle robot (sim_5r6t with unicycles) whose odometry stops: the period with gaps is WARN and
    says how many; a garbage sample is counted and named; a period with odometry again is OK."""
    import yaml
    from fgddf_ros.runtime.controls import ControlRecord
    with open(os.path.join(CONFIG, "sim_5r6t.yaml")) as f:
        raw = yaml.safe_load(f)
    raw["models"]["robot"] = {"type": "unicycle", "Q": raw["models"]["robot"]["Q"]}
    import tempfile
    with tempfile.NamedTemporaryFile("w", suffix=".yaml", delete=False) as f:
        yaml.safe_dump(raw, f)
    sc = load_scenario(f.name)
    os.unlink(f.name)
    rt = RobotRuntime(sc, "robot1", rule="isolated")
    pol = RobotHealth(sc.dt)

    def odo(k, value=(0.5, 0.1)):
        for name in ("r1", "T1", "T2"):
            rt.on_control(ControlRecord("robot1", rt.step_time(k), "odometry", k, name, np.array(value),
                                        np.zeros(4)), now=rt.step_time(k))

    for k in (1, 2):
        odo(k)
        rt.tick(rt.step_time(k) + rt.latency)
    first = pol.report(rt.diagnostics(), rt.step_time(2))
    assert first.level == health.OK, first.message
    for k in (3, 4, 5):   # odometry stopped
        rt.tick(rt.step_time(k) + rt.latency)
    r = pol.report(rt.diagnostics(), rt.step_time(5))
    assert r.level == health.WARN and "3 steps predicted with a control on the gap fallback (9 controls)" in r.message
    assert dict(r.values)["controls/gap"] == 9 and dict(r.values)["controls/gap_steps"] == 3
    odo(6, value=(float("nan"), 0.0))   # garbage: counted, named
    odo(6)
    rt.tick(rt.step_time(6) + rt.latency)
    r = pol.report(rt.diagnostics(), rt.step_time(6))
    assert r.level == health.WARN and "3 control samples rejected (non_finite 3)" in r.message
    assert "gap fallback" not in r.message
    odo(7)
    rt.tick(rt.step_time(7) + rt.latency)
    assert pol.report(rt.diagnostics(), rt.step_time(7)).level == health.OK
