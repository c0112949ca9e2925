"""The simulator's robot odometry and target velocities (``fgddf_ros.sim.odometry``), checked
against oracles computed here: the recording's controls, the bicycle's heading rate
v tan(phi) / L by hand, a noise-free truth's increments, and sample statistics of the noise."""
import copy
import math
import os

import numpy as np
import pytest
import yaml

from fgddf_ros.engine import Bicycle, Kind
from fgddf_ros.engine.errors import ModelError
from fgddf_ros.scenario.loader import load_scenario
from fgddf_ros.sim.mocap import mocap_frames
from fgddf_ros.sim.odometry import body_velocity, simulated_odometry
from fgddf_ros.sim.recording import simulate

from conftest import CONFIG

SIM5 = os.path.join(CONFIG, "sim_5r6t.yaml")
HW = os.path.join(CONFIG, "hardware_2r5t.yaml")


@pytest.fixture
def raw():
    with open(SIM5) as f:
        return yaml.safe_load(f)


def _unicycles(raw):
    raw = copy.deepcopy(raw)
    for k, m in raw["models"].items():
        if m.get("type") == "bicycle":
            raw["models"][k] = {"type": "unicycle", "Q": m["Q"]}
    raw.setdefault("truth", {}).setdefault("robots", {})["turn_rate_amplitude"] = 0.3
    return raw


def _odometry_std(raw, std):
    raw = copy.deepcopy(raw)
    raw.setdefault("truth", {}).setdefault("robots", {})["odometry_std"] = list(std)
    return raw


def _noise_free(raw):
    """The same scenario with Q = 0: the truth moves exactly with the controls."""
    raw = copy.deepcopy(raw)
    for m in raw["models"].values():
        if "Q" in m:
            m["Q"] = 0.0
    return raw


def _poses(sc):
    return {r: next(v for v in sc.robots[r].variables if v.kind is Kind.POSE) for r in sc.robots}


def test_a_unicycle_publishes_its_control_exactly_stamped_at_the_end_of_the_interval(raw):
    sc = load_scenario(_unicycles(raw))
    rec = simulate(sc, 3, steps=80)
    odo = simulated_odometry(sc, rec)
    poses = _poses(sc)
    assert [o.robot for o in odo.robots] == list(sc.robots) and odo.steps == 80
    for o in odo.robots:
        assert o.variable == poses[o.robot] and o.std == (0.0, 0.0)
        np.testing.assert_array_equal(o.stamp_steps, np.arange(1, 81))
        u = np.array([rec.controls[k][o.variable] for k in range(80)])
        np.testing.assert_array_equal(o.v, u[:, 0])
        np.testing.assert_array_equal(o.omega, u[:, 1])
        np.testing.assert_array_equal(o.v, o.true_v)
        assert np.ptp(o.omega) > 0.3     # it turned both ways (amplitude 0.3 rad/s)
        assert o.covariance == [0.0] * 36


def test_a_bicycle_publishes_its_heading_rate_v_tan_phi_over_the_wheelbase(raw):
    L = raw["models"]["robot"]["wheelbase"]
    assert raw["models"]["robot"]["type"] == "bicycle" and L == 0.6
    sc = load_scenario(raw)
    rec = simulate(sc, 5, steps=120)
    odo = simulated_odometry(sc, rec)
    assert len(odo.robots) == 5
    for o in odo.robots:
        assert isinstance(sc.specs[o.variable].dynamics, Bicycle)
        for k in range(120):
            v, phi = rec.controls[k][o.variable]
            assert o.v[k] == v
            assert o.omega[k] == pytest.approx(v * math.tan(phi) / L, rel=1e-12, abs=1e-15)
        assert np.abs(o.omega).max() > 0.1       # steer amplitude 0.1 rad at 1 m/s: up to 0.167 rad/s


def test_the_noise_free_truth_turns_at_the_published_rate_and_dead_reckoning_retraces_it(raw):
    """With Q = 0 the truth is the Euler integration of the exact control: its heading increments
    are omega dt, and the dead-reckoned odometry pose is the truth in the frame of the start pose."""
    sc = load_scenario(_noise_free(raw))
    rec = simulate(sc, 7, steps=100)
    odo = simulated_odometry(sc, rec)
    for o in odo.robots:
        X = rec.truth[o.variable]
        dth = (np.diff(X[:, 2]) + math.pi) % (2 * math.pi) - math.pi
        np.testing.assert_allclose(dth, o.omega * sc.dt, atol=1e-12)
        speed = np.hypot(*np.diff(X[:, :2], axis=0).T) / sc.dt
        np.testing.assert_allclose(speed, o.v, atol=1e-12)
        c, s = math.cos(X[0, 2]), math.sin(X[0, 2])
        rel = (X[:, :2] - X[0, :2]).dot(np.array([[c, -s], [s, c]]))    # R(-theta_0) (p - p_0)
        np.testing.assert_allclose(o.pose[:, :2], rel, atol=1e-9)
        dyaw = (o.pose[:, 2] - (X[:, 2] - X[0, 2]) + math.pi) % (2 * math.pi) - math.pi
        np.testing.assert_allclose(dyaw, 0.0, atol=1e-9)
        assert np.ptp(X[:, 0]) > 1.0


def test_a_controlled_target_publishes_its_displacement_per_second(raw):
    sc = load_scenario(raw)
    rec = simulate(sc, 2, steps=60)
    odo = simulated_odometry(sc, rec)
    targets = [v for v in sc.global_variables if v.kind is Kind.TARGET]
    assert [t.variable for t in odo.targets] == targets and len(targets) == 6
    for t in odo.targets:
        assert t.body == sc.vicon.bodies[t.variable]
        np.testing.assert_array_equal(t.stamp_steps, np.arange(1, 61))
        for k in range(60):
            np.testing.assert_allclose(t.velocity[k] * sc.dt, rec.controls[k][t.variable], rtol=1e-15, atol=1e-17)
        np.testing.assert_allclose(np.hypot(*t.velocity.T), 0.5, rtol=1e-12)   # truth.targets.speed
    exact = load_scenario(_noise_free(raw))
    rx = simulate(exact, 2, steps=60)
    for t in simulated_odometry(exact, rx).targets:
        np.testing.assert_allclose(np.diff(rx.truth[t.variable], axis=0) / exact.dt, t.velocity, atol=1e-12)


def test_odometry_noise_is_seeded_and_has_the_configured_spread(raw):
    std = (0.05, 0.02)
    sc = load_scenario(_odometry_std(raw, std))
    steps = 2000
    rec = simulate(sc, 11, steps=steps)
    a, b = simulated_odometry(sc, rec), simulated_odometry(sc, simulate(sc, 11, steps=steps))
    other = simulated_odometry(sc, simulate(sc, 12, steps=steps))
    ev, ew = [], []
    for oa, ob, oc in zip(a.robots, b.robots, other.robots):
        np.testing.assert_array_equal(oa.v, ob.v)
        np.testing.assert_array_equal(oa.omega, ob.omega)
        np.testing.assert_array_equal(oa.pose, ob.pose)
        assert not np.array_equal(oa.v - oa.true_v, oc.v - oc.true_v)
        assert oa.std == std
        c = oa.covariance
        assert c[0] == std[0] ** 2 and c[35] == std[1] ** 2
        assert all(x == 0.0 for i, x in enumerate(c) if i not in (0, 35))
        ev.append(oa.v - oa.true_v)
        ew.append(oa.omega - oa.true_omega)
    ev, ew = np.array(ev), np.array(ew)            # (robots, steps)
    n = ev.size
    for e, s in ((ev, std[0]), (ew, std[1])):
        assert abs(e.mean()) < 5 * s / math.sqrt(n)
        assert abs(e.std() / s - 1.0) < 5 / math.sqrt(2 * n)     # ~1 % standard error of a sample std
    assert abs(np.corrcoef(ev.ravel(), ew.ravel())[0, 1]) < 5 / math.sqrt(n)
    # each robot its own stream: no two robots share their noise
    for i in range(len(ev)):
        for j in range(i):
            assert abs(np.corrcoef(ev[i], ev[j])[0, 1]) < 5 / math.sqrt(steps)


def test_the_noise_only_scales_one_draw_per_step_and_component(raw):
    """The same seed gives the same standard normals for any odometry_std: the noise of
    [0.1, 0.04] is twice that of [0.05, 0.02], step by step."""
    s1, s2 = load_scenario(_odometry_std(raw, (0.05, 0.02))), load_scenario(_odometry_std(raw, (0.1, 0.04)))
    o1, o2 = simulated_odometry(s1, simulate(s1, 4, steps=50)), simulated_odometry(s2, simulate(s2, 4, steps=50))
    for a, b in zip(o1.robots, o2.robots):
        np.testing.assert_allclose(2 * (a.v - a.true_v), b.v - b.true_v, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(2 * (a.omega - a.true_omega), b.omega - b.true_omega, rtol=1e-12, atol=1e-15)


def test_odometry_noise_leaves_every_other_draw_of_the_seed_unchanged(raw):
    """Recording (truth, controls, measurements) and mocap frames (robots with bodies and marker
    confusions on) are bit-identical with and without odometry noise; the exact velocities too."""
    base = copy.deepcopy(raw)
    for i, r in enumerate(base["robots"], start=1):
        base["robots"][r]["vicon_body"] = "jackal%d" % i
    base.setdefault("truth", {})["mocap_outliers"] = {"radius": 3.0, "prob": 0.5}
    exact, noisy = load_scenario(base), load_scenario(_odometry_std(base, (0.2, 0.1)))
    re, rn = simulate(exact, 9, steps=150), simulate(noisy, 9, steps=150)
    assert re.truth.keys() == rn.truth.keys()
    for v in re.truth:
        np.testing.assert_array_equal(re.truth[v], rn.truth[v])
    for ce, cn in zip(re.controls, rn.controls):
        assert ce.keys() == cn.keys()
        for v in ce:
            np.testing.assert_array_equal(ce[v], cn[v])
    for r in re.measurements:
        for me, mn in zip(re.measurements[r], rn.measurements[r]):
            for a, b in zip(me, mn):
                np.testing.assert_array_equal(a.value, b.value)
    fe, fn = mocap_frames(exact, re), mocap_frames(noisy, rn)
    assert fe.outliers == fn.outliers and fe.outliers > 0 and fe.robots == fn.robots
    for b in fe.published:
        np.testing.assert_array_equal(fe.published[b], fn.published[b])
        np.testing.assert_array_equal(fe.truth[b], fn.truth[b])
        np.testing.assert_array_equal(fe.outlier[b], fn.outlier[b])
    oe, on = simulated_odometry(exact, re), simulated_odometry(noisy, rn)
    for a, b in zip(oe.robots, on.robots):
        np.testing.assert_array_equal(a.v, b.true_v)
        np.testing.assert_array_equal(a.omega, b.true_omega)
        assert not np.array_equal(a.v, b.v)
    for a, b in zip(oe.targets, on.targets):
        np.testing.assert_array_equal(a.velocity, b.velocity)


def test_robots_without_a_controlled_pose_and_uncontrolled_targets_publish_nothing():
    sc = load_scenario(HW)     # bias-only robots; straight_then_turn targets have no control
    odo = simulated_odometry(sc, simulate(sc, 1, steps=30))
    assert odo.robots == [] and odo.targets == []


def test_body_velocity_refuses_a_model_without_a_heading_rate_and_a_recording_without_controls(raw):
    sc = load_scenario(raw)
    target = sc.variable("T1")
    with pytest.raises(ModelError, match="not a bicycle or unicycle"):
        body_velocity(sc.specs[target].dynamics, [1.0, 0.0])
    rec = simulate(sc, 1, steps=5)
    r1 = sc.variable("r1")
    del rec.controls[3][r1]
    with pytest.raises(ModelError, match="no control of r1 at step 3"):
        simulated_odometry(sc, rec)
