"""The mocap simulator's marker confusions over a real ROS master (``truth.mocap_outliers``).

``fgddf experiment`` on the two-robot hardware scenario with confusions within 1.5 m of a robot:
the bag holds the confused motion capture (what the robots' Vicon nodes saw) and the clean truth on
``/mocap_truth``. Checked from the recorded data alone: the two differ exactly at the stamps where
the true target was within the radius of a recorded robot body, where the published pose is that
robot's; the evaluation measures against the clean truth; the bag replays.
"""
import os

import numpy as np
import pytest

from fgddf_ros.analysis.bagio import read_bag
from fgddf_ros.analysis.evaluate import evaluate_bag
from fgddf_ros.analysis.replay import check_replay
from fgddf_ros.analysis.evaluate import scenario_of
from fgddf_ros.programs import experiment

from conftest import CONFIG, require_ros

require_ros()

HW2 = os.path.join(CONFIG, "hardware_2r5t.yaml")
RADIUS = 1.5


@pytest.fixture(scope="module")
def confused(tmp_path_factory):
    d = tmp_path_factory.mktemp("mocap_outliers")
    cfg = d / "outliers.yaml"
    text = open(HW2).read()
    cfg.write_text(text.replace("\ntruth:\n", "\ntruth:\n  mocap_outliers: {radius: %g, prob: 1.0}\n" % RADIUS))
    # seed 3: targets pass within the radius of a robot in the first 20 s (checked below)
    bag = experiment.run(str(cfg), str(d / "out"), rule="hs_ci", success_prob=1.0, duration=20.0, seed=3)
    return read_bag(bag), bag


def test_the_bag_holds_confused_poses_exactly_where_a_target_was_near_a_robot(confused):
    bag, _ = confused
    robots = {b: bag.mocap[b][1][0] for b in ("jackal1", "jackal2")}
    assert sorted(bag.mocap_truth) == sorted(bag.mocap)
    confusions = 0
    for body in ("target%d" % i for i in range(1, 6)):
        ts, xy = bag.mocap[body]
        tt, txy = bag.mocap_truth[body]
        common, i, j = np.intersect1d(ts, tt, return_indices=True)
        assert len(common) >= 0.95 * max(len(ts), len(tt)), body
        for a, b in zip(i, j):
            d = {r: np.hypot(*(txy[b] - p)) for r, p in robots.items()}
            near = min(d, key=d.get)
            if d[near] <= RADIUS:
                confusions += 1
                np.testing.assert_allclose(xy[a], robots[near], atol=1e-9)
            else:
                np.testing.assert_allclose(xy[a], txy[b], atol=1e-9)
    assert confusions >= 3


def test_the_evaluation_uses_the_clean_truth_and_the_bag_replays(confused):
    bag, path = confused
    summary, _, _ = evaluate_bag(path)
    assert "/mocap_truth" in summary["truth"]
    for r in ("robot1", "robot2"):
        for name, v in summary["robots"][r]["variables"].items():
            if name.startswith("T"):
                assert np.isfinite(v["rmse"]) and v["rmse"] < 5.0, (r, name, v["rmse"])
    for robot, c in check_replay(bag, scenario_of(bag)).items():
        assert c.steps > 150 and c.scaled <= 1e-9, c.line()
