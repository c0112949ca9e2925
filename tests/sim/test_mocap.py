"""The mocap simulator's marker confusions (``truth.mocap_outliers``), checked against distances
computed here from the simulated truth and the robots' standing positions."""
import os

import numpy as np
import pytest

from fgddf_ros.scenario.loader import load_scenario
from fgddf_ros.scenario.yaml_nodes import ScenarioError
from fgddf_ros.sim.mocap import mocap_frames
from fgddf_ros.sim.recording import simulate

from conftest import CONFIG

HW = os.path.join(CONFIG, "hardware_2r5t.yaml")


def _with_outliers(tmp_path, block):
    text = open(HW).read()
    assert "\ntruth:\n" in text
    path = tmp_path / "outliers.yaml"
    path.write_text(text.replace("\ntruth:\n", "\ntruth:\n  mocap_outliers: %s\n" % block))
    return load_scenario(str(path))


def test_without_outliers_the_published_poses_are_the_truth():
    sc = load_scenario(HW)
    fr = mocap_frames(sc, simulate(sc, 1, steps=300))
    assert fr.outliers == 0
    for b in fr.published:
        np.testing.assert_array_equal(fr.published[b], fr.truth[b])


def test_a_target_near_a_robot_is_published_at_the_robot(tmp_path):
    sc = _with_outliers(tmp_path, "{radius: 1.5, prob: 1.0}")
    rec = simulate(sc, 1, steps=600)
    fr = mocap_frames(sc, rec)
    robots = {"jackal1": (0.0, -3.0), "jackal2": (3.0, -3.0)}     # (3 i, -3), scenario order
    assert {b: tuple(p) for b, p in fr.robots} == robots
    confused = 0
    for v in sc.global_variables:
        if sc.raw["variables"][v.name]["kind"] != "target":
            continue
        b = sc.vicon.bodies[v]
        for k in range(rec.steps + 1):
            x, y = rec.truth[v][k][0], rec.truth[v][k][2]
            d = {r: np.hypot(x - p[0], y - p[1]) for r, p in robots.items()}
            near = min(d, key=d.get)
            if d[near] <= 1.5:
                confused += 1
                assert fr.outlier[b][k] and tuple(fr.published[b][k]) == robots[near], (b, k)
            else:
                assert not fr.outlier[b][k] and tuple(fr.published[b][k]) == (x, y), (b, k)
    assert confused > 5 and confused == fr.outliers     # targets do pass close to the robots


def test_outlier_probability_thins_the_same_confusions(tmp_path):
    every = mocap_frames(*_run(_with_outliers(tmp_path, "{radius: 1.5, prob: 1.0}")))
    half = mocap_frames(*_run(_with_outliers(tmp_path, "{radius: 1.5, prob: 0.5}")))
    again = mocap_frames(*_run(_with_outliers(tmp_path, "{radius: 1.5, prob: 0.5}")))
    assert 0 < half.outliers < every.outliers
    for b in every.outlier:
        assert not (half.outlier[b] & ~every.outlier[b]).any()        # a subset
        np.testing.assert_array_equal(half.outlier[b], again.outlier[b])   # seeded


def _run(sc):
    return sc, simulate(sc, 1, steps=600)


@pytest.mark.parametrize("block,key", [("{radius: -1.0}", "radius"), ("{prob: 1.5}", "prob"),
                                       ("{radius: 1.0, probability: 0.5}", "probability")])
def test_bad_outlier_settings_name_the_key(tmp_path, block, key):
    with pytest.raises(ScenarioError, match=key):
        _with_outliers(tmp_path, block)


def test_robots_with_a_pose_move_with_their_truth_and_a_target_near_one_is_confused_with_it(tmp_path):
    """sim_5r6t with motion-capture bodies for its robots: each robot body is its simulated pose
    (position and yaw) at every step, and a target's confusion takes the robot's position of that
    step (the nearest body, found here from the truth)."""
    import yaml
    with open(os.path.join(CONFIG, "sim_5r6t.yaml")) as f:
        raw = yaml.safe_load(f)
    for i, r in enumerate(raw["robots"], start=1):
        raw["robots"][r]["vicon_body"] = "jackal%d" % i
    raw.setdefault("truth", {})["mocap_outliers"] = {"radius": 3.0, "prob": 1.0}
    p = tmp_path / "moving.yaml"
    p.write_text(yaml.safe_dump(raw))
    sc = load_scenario(str(p))
    rec = simulate(sc, 2, steps=200)
    fr = mocap_frames(sc, rec)
    poses = {"jackal%d" % i: sc.variable("r%d" % i) for i in range(1, 6)}
    assert [b for b, _ in fr.robots] == sorted(poses)
    for b, v in poses.items():
        np.testing.assert_array_equal(fr.truth[b], rec.truth[v][:, :2])
        np.testing.assert_array_equal(fr.yaw[b], rec.truth[v][:, 2])
        assert np.ptp(fr.truth[b][:, 0]) > 1.0   # it drove
    assert fr.outliers > 0
    for b, v, pos in fr.targets:
        xy = rec.truth[v][:, pos]
        for k in np.flatnonzero(fr.outlier[b]):
            d = {rb: np.hypot(*(xy[k] - rec.truth[pv][k, :2])) for rb, pv in poses.items()}
            nearest = min(d, key=d.get)
            assert d[nearest] <= 3.0
            np.testing.assert_array_equal(fr.published[b][k], rec.truth[poses[nearest]][k, :2])
        for k in np.flatnonzero(~fr.outlier[b]):
            np.testing.assert_array_equal(fr.published[b][k], xy[k])


def test_marker_confusions_need_a_robot_body(tmp_path):
    """sim_5r6t without motion-capture bodies for its robots: with mocap_outliers on, no target is
    confused (nothing to confuse it with), and every published pose is the truth."""
    import yaml
    with open(os.path.join(CONFIG, "sim_5r6t.yaml")) as f:
        raw = yaml.safe_load(f)
    for rb in raw["robots"].values():
        rb.pop("vicon_body", None)
    raw.setdefault("truth", {})["mocap_outliers"] = {"radius": 3.0, "prob": 1.0}
    p = tmp_path / "nobodies.yaml"
    p.write_text(yaml.safe_dump(raw))
    sc = load_scenario(str(p))
    fr = mocap_frames(sc, simulate(sc, 2, steps=50))
    assert fr.robots == [] and fr.outliers == 0
    for b in fr.published:
        np.testing.assert_array_equal(fr.published[b], fr.truth[b])
