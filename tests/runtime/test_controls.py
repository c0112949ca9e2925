"""The control intake (fgddf_ros.runtime.controls): odometry samples of a unicycle robot matched
to steps by stamp, every bad input counted under its reason with nothing else changed, and the
gap fallback; expected values computed here from the rules of the module docstring."""
import math
import os

import numpy as np
import pytest
import yaml

from fgddf_ros.engine import Control
from fgddf_ros.runtime.clock import StepClock
from fgddf_ros.runtime.controls import ControlIntake, ControlLimits, ControlRecord
from fgddf_ros.scenario.loader import load_scenario

from conftest import CONFIG

T0, DT = 1765900000.037, 0.1


@pytest.fixture(scope="module")
def unicycles(tmp_path_factory):
    """sim_5r6t with its bicycle robots as unicycles."""
    with open(os.path.join(CONFIG, "sim_5r6t.yaml")) as f:
        raw = yaml.safe_load(f)
    for k, m in raw["models"].items():
        if m.get("type") == "bicycle":
            raw["models"][k] = {"type": "unicycle", "Q": m["Q"]}
    p = tmp_path_factory.mktemp("uni") / "uni.yaml"
    p.write_text(yaml.safe_dump(raw))
    return load_scenario(str(p))


def intake(sc, robot="robot1", **limits):
    scope = sc.make_agent(robot).scope
    dyn = {v: sc.specs[v].dynamics for v in scope}
    return ControlIntake(scope, dyn, StepClock(T0, DT, 0.03, 0.0), sc.integrity.stamp_future,
                         ControlLimits(**limits),
                         velocity=[v for v in scope if sc.specs[v].dynamics_type == "controlled_position"])


def rec(stamp, value, cov=(0.01, 0.0, 0.0, 0.04), variable="r1", seq=0):
    return ControlRecord("robot1", stamp, "odom", seq, variable, np.asarray(value, dtype=float),
                         np.asarray(cov, dtype=float))


def test_samples_of_a_step_are_averaged_and_a_gap_is_zero_velocity_with_its_noise(unicycles):
    ci = intake(unicycles)
    r1, d, form = ci.controlled["r1"]
    assert r1.name == "r1" and d == 2 and form == "twist"
    # the known-motion targets of sim_5r6t take their control too (a world velocity)
    assert sorted(ci.controlled) == ["T1", "T2", "r1"] and ci.controlled["T1"][2] == "velocity"
    # 100 Hz odometry: stamps T0 + 0.01 .. T0 + 0.10 belong to step 1, T0 + 0.11 .. to step 2
    vals = [(0.5 + 0.01 * i, 0.1 * math.sin(i)) for i in range(1, 16)]
    covs = [np.diag([0.01 * i, 0.002 * i]) for i in range(1, 16)]
    for i, (v, c) in enumerate(zip(vals, covs), start=1):
        assert ci.offer(rec(T0 + 0.01 * i, v, c.ravel(), seq=i), 0, now=T0 + 0.2) == "queued"
    u = ci.take(1)[r1]
    assert isinstance(u, Control)
    assert np.allclose(u.value, np.mean(vals[:10], axis=0), atol=1e-15)
    assert np.allclose(u.cov, sum(covs[:10]) / 10, atol=1e-15)
    u = ci.take(2)[r1]
    assert np.allclose(u.value, np.mean(vals[10:], axis=0), atol=1e-15)
    # step 3: nothing came; the fallback, counted
    u = ci.take(3)[r1]
    assert np.array_equal(u.value, [0.0, 0.0]) and np.array_equal(u.cov, np.diag([1.0, 1.0]))
    # (the targets, sent nothing, fell back at each of the 3 steps: 6 gaps; r1 once)
    assert dict(ci.counts) == {"accepted": 15, "gap": 7, "gap_steps": 3} and sorted(ci.gaps) == ["T1", "T2", "r1"]


def test_every_bad_sample_is_counted_once_under_its_reason_and_changes_nothing(unicycles):
    good = [rec(T0 + 0.02, (0.4, 0.1), seq=1), rec(T0 + 0.07, (0.6, -0.1), seq=2)]
    bad = {
        "rejected:unknown_variable": rec(T0 + 0.05, (0.4, 0.1), variable="r2"),
        "rejected:wrong_dims": rec(T0 + 0.05, (0.4, 0.1, 0.0)),
        "rejected:non_finite": rec(T0 + 0.05, (float("nan"), 0.1)),
        "rejected:out_of_bounds": rec(T0 + 0.05, (12.0, 0.1)),
        "rejected:not_symmetric": rec(T0 + 0.05, (0.4, 0.1), (0.01, 0.002, 0.0, 0.04)),
        "rejected:not_positive_semidefinite": rec(T0 + 0.05, (0.4, 0.1), (0.01, 0.0, 0.0, -0.04)),
        "rejected:future_stamp": rec(T0 + 50.0, (0.4, 0.1)),
    }
    clean, ci = intake(unicycles), intake(unicycles)
    for g in good:
        assert clean.offer(g, 0, now=T0 + 0.08) == "queued"
        assert ci.offer(g, 0, now=T0 + 0.08) == "queued"
    for reason, r in bad.items():
        status = ci.offer(r, 0, now=T0 + 0.08)
        assert status.startswith(reason.replace("rejected:", "rejected: ")), (reason, status)
    nan_stamp = rec(float("nan"), (0.4, 0.1))
    assert ci.offer(nan_stamp, 0, now=T0 + 0.08).startswith("rejected: non_finite")
    text = ControlRecord("robot1", T0 + 0.05, "odom", 9, "r1", ["fast", "left"], [0.01, 0.0, 0.0, 0.04])
    assert ci.offer(text, 0, now=T0 + 0.08).startswith("rejected: non_finite")
    text_stamp = rec("soon", (0.4, 0.1))
    assert ci.offer(text_stamp, 0, now=T0 + 0.08).startswith("rejected: non_finite")
    expected = dict({k: 1 for k in bad}, accepted=2)
    expected["rejected:non_finite"] = 4
    assert dict(ci.counts) == expected
    a, b = clean.take(1), ci.take(1)
    v = ci.controlled["r1"][0]
    assert np.array_equal(a[v].value, b[v].value) and np.array_equal(a[v].cov, b[v].cov)
    # after step 1 was predicted, a sample stamped in it is stale
    assert ci.offer(rec(T0 + 0.09, (0.4, 0.1)), 1, now=T0 + 0.2) == "stale" and ci.counts["stale"] == 1
    # a flood beyond the queue's bound is counted, not stored
    small = intake(unicycles, max_pending=3)
    st = [small.offer(rec(T0 + 0.15, (0.1, 0.0), seq=i), 1, now=T0 + 0.2) for i in range(5)]
    assert st[:3] == ["queued"] * 3 and all(s.startswith("rejected: queue_full") for s in st[3:])
    assert len(small.pending) == 3
    # a sample of a step that was predicted without it (a catch-up took steps 1 and 2 at once) is stale
    late = intake(unicycles)
    assert late.offer(rec(T0 + 0.05, (0.3, 0.0)), 0, now=T0 + 0.3) == "queued"
    assert late.offer(rec(T0 + 0.15, (0.5, 0.0)), 0, now=T0 + 0.3) == "queued"
    u = late.take(2)   # step 1's sample is not in (t_1, t_2]
    assert np.array_equal(u[late.controlled["r1"][0]].value, [0.5, 0.0]) and late.counts["stale"] == 1


def test_a_target_velocity_is_its_displacement_and_a_bicycle_gets_the_steering_of_the_rate():
    """controlled_position: u = v dt, M_u = dt^2 M; bicycle: phi = atan(L w / v) with the first-order
    covariance J M J^T (J by central differences here), and zero speed with a rate is out of bounds."""
    sc = load_scenario(os.path.join(CONFIG, "sim_5r6t.yaml"))
    ci = intake(sc)
    t1 = ci.controlled["T1"][0]
    assert ci.offer(ControlRecord("robot1", T0 + 0.1, "mocap", 1, "T1", np.array([0.3, -0.4]), np.diag([0.04, 0.09]).ravel()),
                    0, now=T0 + 0.1) == "queued"
    w, M = 0.25, np.array([[0.01, 0.001], [0.001, 0.04]])
    assert ci.offer(rec(T0 + 0.1, (1.2, w), M.ravel()), 0, now=T0 + 0.1) == "queued"
    u = ci.take(1)
    assert np.allclose(u[t1].value, [0.03, -0.04], atol=1e-15)
    assert np.allclose(u[t1].cov, np.diag([0.04, 0.09]) * DT ** 2, atol=1e-17)
    L = sc.specs[sc.variable("r1")].dynamics.L
    ur = u[sc.variable("r1")]
    assert ur.value[0] == 1.2 and abs(ur.value[1] - math.atan(L * w / 1.2)) < 1e-15
    # the bicycle turns at the odometry's rate: v tan(phi) / L == w
    assert abs(1.2 * math.tan(ur.value[1]) / L - w) < 1e-12
    f = lambda x: np.array([x[0], math.atan(L * x[1] / x[0])])
    h = 1e-6
    J = np.column_stack([(f(np.array([1.2, w]) + h * e) - f(np.array([1.2, w]) - h * e)) / (2 * h) for e in np.eye(2)])
    assert np.allclose(ur.cov, J @ M @ J.T, atol=1e-9)
    before = dict(ci.counts)
    assert ci.offer(rec(T0 + 0.2, (0.0, 0.3)), 1, now=T0 + 0.2).startswith("rejected: out_of_bounds")
    assert ci.counts["rejected:out_of_bounds"] == 1 and not ci.pending
    assert {k: v for k, v in ci.counts.items() if k != "rejected:out_of_bounds"} == before
    # a target moving faster than speed_max is out of bounds (its speed, not a component)
    assert ci.offer(ControlRecord("robot1", T0 + 0.2, "mocap", 2, "T1", np.array([4.0, 4.0]), np.zeros(4)),
                    1, now=T0 + 0.2).startswith("rejected: out_of_bounds")


def test_complete_waits_for_a_sample_at_or_after_the_step_time_of_each_heard_variable(unicycles):
    """A producer delivers in stamp order: a sample stamped t_k or later means all of (t_{k-1}, t_k] is in
    (50 Hz odometry between step times completes with the first sample after t_k)."""
    ci = intake(unicycles)
    assert not ci.complete(1)   # nothing heard yet: every controlled variable counts as heard at the start
    for i, name in enumerate(["r1", "T1", "T2"]):
        ci.offer(rec(T0 + 0.08, (0.2, 0.0), variable=name, seq=i), 0, now=T0 + 0.1)
    assert not ci.complete(1)   # 0.08 < t_1: more may come
    for i, name in enumerate(["r1", "T1"]):
        ci.offer(rec(T0 + 0.1, (0.2, 0.0), variable=name, seq=10 + i), 0, now=T0 + 0.1)
    assert not ci.complete(1)   # T2 not yet
    ci.offer(rec(T0 + 0.12, (0.2, 0.0), variable="T2", seq=20), 0, now=T0 + 0.13)
    assert ci.complete(1)
    ci.take(1)
    from fgddf_ros.runtime.intake import SILENT_STEPS
    for k in range(2, 3 + SILENT_STEPS):   # silent for more than SILENT_STEPS steps: no longer waited for
        ci.take(k)
    assert ci.complete(3 + SILENT_STEPS)
    r1 = ci.controlled["r1"][0]
    given = {r1: Control(np.array([0.7, 0.1]), np.diag([0.02, 0.03]))}
    k = 3 + SILENT_STEPS
    ci.preset(k, given)
    ci.offer(rec(ci.clock.step_time(k), (0.1, 0.0)), k - 1, now=ci.clock.step_time(k))
    out = ci.take(k)
    assert out[r1] is given[r1] and sorted(ci.gaps) == ["T1", "T2"]
    ci.preset(k + 1, None)   # a record from before the controls: predicted without any
    assert ci.take(k + 1) == {} and ci.gaps == []


def test_a_bicycle_averages_in_twist_space_and_converts_once():
    """Two samples of one step, (1.0, 0.0) and (0.001, 0.01): the step's heading rate is the mean rate
    0.005 rad/s (averaging steering angles would turn at 0.7 rad/s); the queued sample does not change
    with the caller's arrays; a near-zero speed with a rate is refused."""
    sc = load_scenario(os.path.join(CONFIG, "sim_5r6t.yaml"))
    ci = intake(sc)
    L = sc.specs[sc.variable("r1")].dynamics.L
    cov = np.array([0.01, 0.0, 0.0, 0.02])
    assert ci.offer(rec(T0 + 0.05, (1.0, 0.0), cov), 0, now=T0 + 0.1) == "queued"
    assert ci.offer(rec(T0 + 0.1, (0.001, 0.01), cov.copy()), 0, now=T0 + 0.1) == "queued"
    cov[:] = [-5.0, float("nan"), 0.0, float("nan")]   # the caller reuses its buffer
    u = ci.take(1)[sc.variable("r1")]
    v = 0.5005
    assert abs(u.value[0] - v) < 1e-15 and abs(v * math.tan(u.value[1]) / L - 0.005) < 1e-12
    assert np.isfinite(u.cov).all() and u.cov[0, 0] == 0.01
    assert ci.offer(rec(T0 + 0.15, (1e-7, 0.5)), 1, now=T0 + 0.2).startswith("rejected: out_of_bounds")


def test_a_shared_target_predicted_on_the_gap_fallback_makes_its_links_fuse_by_intersection():
    """sim_5r6t: robot1 gets T2's twist at step 2 but robot2 does not: robot2's link to robot1 (T2) forgets
    its account, and both ends fuse the step by intersection (counted in the links' fallbacks), not by a
    channel filter whose common parts differ."""
    from fgddf_ros.runtime.robot import RobotRuntime
    sc = load_scenario(os.path.join(CONFIG, "sim_5r6t.yaml"))
    rts = {r: RobotRuntime(sc, r, start_time=T0) for r in ("robot1", "robot2")}
    names = {"robot1": ("r1", "T1", "T2"), "robot2": ("r2", "T2", "T3")}

    def feed(r, k, skip=()):
        for n in names[r]:
            if n not in skip:
                value = (0.9, 0.05) if n.startswith("r") else (0.3, -0.2)
                rts[r].on_control(ControlRecord(r, T0 + k * DT, "sim", k, n, np.array(value), np.zeros(4)),
                                  now=T0 + k * DT)

    for k in (1, 2, 3):
        feed("robot1", k)
        feed("robot2", k, skip=("T2",) if k == 2 else ())
        msgs = {r: rt.tick(T0 + k * DT + rt.latency)[0] for r, rt in rts.items()}
        for r, ms in msgs.items():
            for m in ms:
                if m.recipient in rts:
                    rts[m.recipient].on_fusion_message(m, T0 + k * DT + 0.05)
    link21 = rts["robot2"].agent.links["robot1"]
    assert rts["robot2"].controls.counts["gap_steps"] == 1
    assert sum(link21.fallback.values()) >= 1 and sum(rts["robot1"].agent.links["robot2"].fallback.values()) >= 1
    assert link21.fused_ci >= 1


def test_a_linear_model_with_an_optional_input_is_not_controlled():
    """hardware_2r5t's constant-velocity targets have an input matrix, but no control is given them."""
    sc = load_scenario(os.path.join(CONFIG, "hardware_2r5t.yaml"))
    ci = intake(sc)
    assert ci.controlled == {} and ci.take(1) == {} and ci.complete(1) and not ci.counts


def test_the_runtime_predicts_a_pose_with_its_odometry_as_a_covariance_form_ekf_and_records_it(unicycles):
    """No measurement: the pose after one step is x1 = f(x0, u), P1 = F P0 F^T + G M G^T + Q with u, M the
    mean of the step's samples (computed here by hand), and the record lists the control."""
    from fgddf_ros.runtime.robot import RobotRuntime
    rt = RobotRuntime(unicycles, "robot1", rule="isolated", start_time=T0)
    r1 = unicycles.variable("r1")
    samples = [((0.8, 0.3), np.diag([0.01, 0.02])), ((0.9, 0.1), np.diag([0.03, 0.02]))]
    for i, (u, M) in enumerate(samples):
        assert rt.on_control(rec(T0 + 0.04 + 0.05 * i, u, M.ravel(), seq=i), now=T0 + 0.1) == "queued"
    rt.tick(T0 + DT + rt.latency)
    rt.flush()
    (out,) = [r for r in rt.take_finished() if r.step == 1]
    sp = unicycles.specs[r1]
    x0, P0 = np.asarray(sp.prior_mean, dtype=float), np.asarray(sp.prior_cov, dtype=float)
    v, w = 0.85, 0.2
    M = np.diag([0.02, 0.02])
    th = x0[2]
    x1 = x0 + DT * np.array([v * math.cos(th), v * math.sin(th), w])
    F = np.array([[1, 0, -v * math.sin(th) * DT], [0, 1, v * math.cos(th) * DT], [0, 0, 1]])
    G = np.array([[math.cos(th) * DT, 0], [math.sin(th) * DT, 0], [0, DT]])
    P1 = F @ P0 @ F.T + G @ M @ G.T + np.asarray(sp.dynamics.Q)
    s = out.block("r1")
    assert np.allclose(out.mean[s], x1, atol=1e-12)
    assert np.allclose(out.cov[s, s], P1, rtol=1e-10, atol=1e-12)
    got = {c[0]: c for c in out.controls}
    assert np.allclose(got["r1"][1], [v, w]) and np.allclose(got["r1"][2], M) and not got["r1"][3]
    assert got["T1"][3] and got["T2"][3]   # the targets had no twist: the gap fallback, flagged
    assert rt.diagnostics()["controls"] == {"accepted": 2, "gap": 2, "gap_steps": 1}


def test_the_wire_decoders_read_the_documented_fields():
    """decode_odometry: [v, omega] = twist.linear.x, twist.angular.z, their covariance the rows/columns 0
    and 5 of the 6x6 twist covariance; decode_command: diag(std^2) at the arrival stamp; decode_controls:
    the Estimate's control_* fields, sizes checked."""
    from types import SimpleNamespace as NS
    from fgddf_ros.engine import MessageError
    from fgddf_ros.runtime import wire
    C = np.arange(36, dtype=float).reshape(6, 6)
    msg = NS(header=NS(stamp=NS(secs=12, nsecs=500000000), seq=7),
             twist=NS(twist=NS(linear=NS(x=0.4, y=9.0, z=9.0), angular=NS(x=9.0, y=9.0, z=-0.2)),
                      covariance=C.ravel().tolist()))
    r = wire.decode_odometry(msg, "robot1", "r1")
    assert r.stamp == 12.5 and r.seq == 7 and r.variable == "r1" and r.value.tolist() == [0.4, -0.2]
    assert r.cov.tolist() == [C[0, 0], C[0, 5], C[5, 0], C[5, 5]]
    short = NS(header=msg.header, twist=NS(twist=msg.twist.twist, covariance=[0.0] * 35))
    assert wire.decode_odometry(short, "robot1", "r1").cov.size == 0   # -> wrong_dims at the intake
    cmd = wire.decode_command(NS(linear=NS(x=0.3), angular=NS(z=0.1)), "robot1", "r1", 5.0, (0.1, 0.2))
    assert cmd.stamp == 5.0 and cmd.value.tolist() == [0.3, 0.1] and np.allclose(cmd.cov, [0.01, 0, 0, 0.04])
    tw = wire.decode_target_twist(NS(header=msg.header, twist=NS(linear=NS(x=0.5, y=-0.5, z=3.0))), "robot1", "T1")
    assert tw.value.tolist() == [0.5, -0.5] and not tw.cov.any()
    est = NS(control_variables=["r1", "T1"], control_dims=[2, 2], control_values=[1, 2, 3, 4],
             control_covariances=list(range(8)), control_gaps=[False, True])
    (a, b) = wire.decode_controls(est)
    assert a[0] == "r1" and a[1].tolist() == [1, 2] and a[2].tolist() == [[0, 1], [2, 3]] and not a[3]
    assert b[0] == "T1" and b[2].tolist() == [[4, 5], [6, 7]] and b[3]
    est.control_covariances = list(range(7))
    with pytest.raises(MessageError) as e:
        wire.decode_controls(est)
    assert e.value.reason == "wrong_dims"
