"""Relative (range-bearing) measurements from known poses (:mod:`fgddf_ros.sim.relative`), the
scenario's ``max_range`` and the offline simulator's sensing-range cut.

Oracles are written here: range = hypot(dx, dy), bearing = atan2(dy, dx) - yaw wrapped by hand.
"""
import math
import os

import numpy as np
import pytest
import yaml

from fgddf_ros.engine import Kind, RangeBearing, Variable
from fgddf_ros.engine.errors import ModelError
from fgddf_ros.programs.runbag import team_bodies
from fgddf_ros.scenario.loader import load_scenario
from fgddf_ros.scenario.yaml_nodes import ScenarioError
from fgddf_ros.sim.montecarlo import aggregate, run_once
from fgddf_ros.sim.recording import simulate
from fgddf_ros.sim.relative import measure, true_range, within_range, yaw_of_quaternion

from conftest import CONFIG
from oracles import wrapped

JACKAL = os.path.join(CONFIG, "jackal_3r4t_nonlinear.yaml")
R = np.diag([0.09, 0.0012])


@pytest.fixture
def models():
    r = Variable("r1", 3, Kind.POSE)
    t = Variable("T1", 4, Kind.TARGET)
    return (RangeBearing(r, R, landmark=[4.0, -3.0], name="lm"),
            RangeBearing(r, R, target=t, target_xy=(0, 2), name="tg"))


def test_landmark_measurement_is_hypot_and_atan2_minus_yaw_wrapped(models):
    lm, _ = models
    pose = [1.0, 1.0, 2.9]   # atan2(-4, 3) - 2.9 = -3.54: wraps to +2.74
    z = measure(lm, pose)
    assert z[0] == pytest.approx(5.0, abs=1e-12)
    expect = wrapped(math.atan2(-4.0, 3.0) - 2.9)
    assert expect > 0
    assert z[1] == pytest.approx(expect, abs=1e-12)
    v = np.array([0.2, 0.5])   # noise pushes the bearing over pi again
    zn = measure(lm, pose, noise=v)
    assert zn[0] == pytest.approx(5.2, abs=1e-12)
    assert zn[1] == pytest.approx(wrapped(math.atan2(-4.0, 3.0) - 2.9 + 0.5), abs=1e-12)
    assert -math.pi < zn[1] <= math.pi


def test_target_measurement_uses_the_given_position(models):
    _, tg = models
    rng = np.random.default_rng(7)
    for _ in range(50):
        pose = [rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-math.pi, math.pi)]
        xy = rng.uniform(-5, 5, 2)
        v = rng.normal(0, [0.3, 0.03])
        z = measure(tg, pose, xy, v)
        dx, dy = xy[0] - pose[0], xy[1] - pose[1]
        assert z[0] == pytest.approx(math.hypot(dx, dy) + v[0], abs=1e-12)
        assert z[1] == pytest.approx(wrapped(math.atan2(dy, dx) - pose[2] + v[1]), abs=1e-12)
        assert true_range(tg, pose, xy) == pytest.approx(math.hypot(dx, dy), abs=1e-12)


def test_the_target_position_is_required_exactly_for_target_models(models):
    lm, tg = models
    with pytest.raises(ModelError, match="tg"):
        measure(tg, [0, 0, 0])
    with pytest.raises(ModelError, match="lm"):
        measure(lm, [0, 0, 0], [1.0, 2.0])
    with pytest.raises(ModelError, match="pose"):
        measure(lm, [0, 0])
    with pytest.raises(ModelError, match="min_range"):   # on the point: no bearing
        measure(tg, [1.0, 2.0, 0.0], [1.0, 2.0])


def test_within_range_cuts_at_max_range(models):
    lm, tg = models
    pose = [1.0, 1.0, 0.0]   # 5 m from the landmark
    assert within_range(lm, pose, math.inf)
    assert within_range(lm, pose, 5.0 + 1e-9)
    assert not within_range(lm, pose, 5.0 - 1e-9)
    assert within_range(tg, pose, 3.0, [1.0, 4.0])
    assert not within_range(tg, pose, 2.9, [1.0, 4.0])


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.0, 3.1, -3.1])
@pytest.mark.parametrize("scale", [1.0, 0.5, 3.0])
def test_yaw_of_a_yaw_quaternion_normalised_first(yaw, scale):
    q = scale * np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])
    assert yaw_of_quaternion(*q) == pytest.approx(yaw, abs=1e-12)


def test_a_quaternion_that_cannot_be_normalised_has_no_yaw():
    assert yaw_of_quaternion(0.0, 0.0, 0.0, 0.0) is None
    assert yaw_of_quaternion(0.0, 0.0, float("nan"), 1.0) is None
    assert yaw_of_quaternion(float("inf"), 0.0, 0.0, 1.0) is None


# -- scenario key ---------------------------------------------------------------------------------

def _raw():
    with open(JACKAL) as f:
        return yaml.safe_load(f)


def test_max_range_is_read_and_defaults_to_unlimited():
    sc = load_scenario(JACKAL)
    kinds = [(s.kind, s.max_range) for s in sc.robots["robot2"].sensors]
    assert kinds == [("range_bearing_landmarks", math.inf), ("range_bearing_target", 15.0),
                     ("range_bearing_target", 15.0)]
    hw = load_scenario(os.path.join(CONFIG, "hardware_2r5t.yaml"))
    assert all(s.max_range == math.inf for r in hw.robots.values() for s in r.sensors)


@pytest.mark.parametrize("value, words", [(0.0, "must be > 0"), (-3.0, "must be > 0"), ("far", "expected a number"),
                                          (float("nan"), "must be finite"), (float("inf"), "must be finite")])
def test_a_bad_max_range_names_the_key(value, words):
    d = _raw()
    d["robots"]["robot3"]["sensors"][2]["max_range"] = value
    with pytest.raises(ScenarioError) as e:
        load_scenario(d)
    assert e.value.path == "robots.robot3.sensors[2].max_range"
    assert words in str(e.value)
    d = _raw()
    d["robots"]["robot1"]["sensors"][0]["max_range"] = -1.0   # landmarks too
    with pytest.raises(ScenarioError, match=r"robots\.robot1\.sensors\[0\]\.max_range: must be > 0"):
        load_scenario(d)


def test_max_range_is_not_a_key_of_linear_sensors():
    with open(os.path.join(CONFIG, "hardware_2r5t.yaml")) as f:
        d = yaml.safe_load(f)
    d["robots"]["robot1"]["sensors"][0]["max_range"] = 5.0
    with pytest.raises(ScenarioError, match=r"robots\.robot1\.sensors\[0\]\.max_range: unknown key"):
        load_scenario(d)


# -- the offline simulator ------------------------------------------------------------------------

def test_out_of_range_measurements_are_dropped_and_every_other_draw_is_unchanged():
    """robot1's T2 sensor at 4 m and its landmarks at 8 m: the recording keeps exactly the
    measurements whose true range (computed here) is within them; every kept value is that of the
    unlimited run, bit for bit."""
    d = _raw()
    d["robots"]["robot1"]["sensors"][2]["max_range"] = 4.0
    d["robots"]["robot1"]["sensors"][0]["max_range"] = 8.0
    cut = load_scenario(d)
    full = load_scenario(_raw())
    a, b = simulate(full, 11, steps=200), simulate(cut, 11, steps=200)
    for v in a.truth:
        np.testing.assert_array_equal(a.truth[v], b.truth[cut.variable(v.name)])
    r1 = full.variable("r1")
    t2 = full.variable("T2")
    kept = dropped = 0
    for k in range(1, 201):
        by_name = {m.model.name: m.value for m in b.measurements["robot1"][k - 1]}
        for m in a.measurements["robot1"][k - 1]:
            x, y = a.truth[r1][k, 0], a.truth[r1][k, 1]
            if m.model.target is not None and m.model.target.name == "T2":
                p = a.truth[t2][k, [0, 2]]
                limit = 4.0
            elif m.model.target is None:
                p, limit = m.model.landmark, 8.0
            else:
                p, limit = None, math.inf
            inside = p is None or math.hypot(p[0] - x, p[1] - y) <= limit
            if inside:
                kept += 1
                np.testing.assert_array_equal(by_name[m.model.name], m.value)
            else:
                dropped += 1
                assert m.model.name not in by_name
        assert len(by_name) == len(b.measurements["robot1"][k - 1])   # one per model at most
    assert kept > 200 and dropped > 50, (kept, dropped)
    for r in ("robot2", "robot3"):   # the other robots: the same values
        for ka, kb in zip(a.measurements[r], b.measurements[r]):
            assert [m.value.tolist() for m in ka] == [m.value.tolist() for m in kb]
    # a missing-measurement recording of the cut run still works on the shorter lists
    assert sum(len(x) for x in b.with_missing(0.5).measurements["robot1"]) < sum(len(x) for x in
                                                                                b.measurements["robot1"])


def test_without_max_range_every_model_is_measured_every_step(tmp_path):
    """(15 m covers the arena; the blind zone, min_range, is taken out here)"""
    raw = _raw()
    for rb in raw["robots"].values():
        for s in rb["sensors"]:
            s.pop("min_range", None)
    p = tmp_path / "open.yaml"
    p.write_text(yaml.safe_dump(raw))
    sc = load_scenario(str(p))
    rec = simulate(sc, 2, steps=100)
    for r, rb in sc.robots.items():
        assert all([m.model for m in ms] == rb.models for ms in rec.measurements[r])


def test_a_monte_carlo_on_the_jackal_scenario_fuses_close_to_centralized():
    sc = load_scenario(JACKAL)
    runs = [run_once(sc, s, ["centralized", "hs_cf", "hs_ci"], steps=150) for s in (0, 1)]
    summary = aggregate(sc, runs)
    assert sorted(k.rule for k in summary) == ["centralized", "hs_cf", "hs_ci"]
    for key, res in summary.items():
        rule = key.rule
        for robot, rr in res["robots"].items():
            assert rr["target_rmse_mean"] < 0.5, (rule, robot, rr["target_rmse_mean"])
            assert rr["nees_mean"] < 2.0 * rr["nees_dim"], (rule, robot, rr["nees_mean"])


def test_the_team_subscribes_to_every_target_body_and_its_own_bodies():
    bodies = team_bodies(load_scenario(JACKAL))
    assert bodies == {"jackal1": ("robot1", ["robot1"]), "jackal2": ("robot2", ["robot2"]),
                      "jackal3": ("robot3", ["robot3"]), "target1": ("T1", ["robot1"]),
                      "target2": ("T2", ["robot1", "robot2"]), "target3": ("T3", ["robot2", "robot3"]),
                      "target4": ("T4", ["robot3"])}


def test_a_blind_zone_drops_the_near_points_offline_and_is_checked_at_load(tmp_path):
    """min_range: a target nearer than it is not measured by the simulator (every other draw unchanged);
    min_range must be non-negative and below max_range (errors name the key path)."""
    def scenario(value, name):
        r = _raw()
        for rb in r["robots"].values():
            for s in rb["sensors"]:
                if s["type"] == "range_bearing_target":
                    s.pop("min_range", None)
                    if value is not None:
                        s["min_range"] = value
        p = tmp_path / name
        p.write_text(yaml.safe_dump(r))
        return load_scenario(str(p))

    open_sc, blind = scenario(None, "open.yaml"), scenario(3.0, "blind.yaml")
    a, b = simulate(open_sc, 3, steps=150), simulate(blind, 3, steps=150)
    dropped = 0
    for r in open_sc.robots:
        for k in range(150):
            got = {m.model.name: m.value for m in b.measurements[r][k]}
            for m in a.measurements[r][k]:
                if m.model.target is None:
                    assert np.array_equal(got[m.model.name], m.value)
                    continue
                pose = a.truth[m.model.pose][k + 1]
                t = a.truth[m.model.target][k + 1][list(m.model.target_xy)]
                near = math.hypot(t[0] - pose[0], t[1] - pose[1]) < 3.0
                assert (m.model.name not in got) == near
                if near:
                    dropped += 1
                else:
                    assert np.array_equal(got[m.model.name], m.value)
    assert dropped > 0
    for bad, key in ((-1.0, "must be"), (20.0, "below max_range")):
        with pytest.raises(ScenarioError) as e:
            scenario(bad, "bad.yaml")
        assert "sensors[1].min_range" in str(e.value) and key in str(e.value)
