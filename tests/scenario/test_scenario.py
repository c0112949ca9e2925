"""Scenario loader: every kind of bad file gets its own error naming the key path."""
import copy
import os

import numpy as np
import pytest
import yaml

from fgddf_ros.scenario.yaml_nodes import ScenarioError
from fgddf_ros.scenario.loader import load_scenario

from conftest import CONFIG

HW = os.path.join(CONFIG, "hardware_2r5t.yaml")


@pytest.fixture
def raw():
    with open(HW) as f:
        return yaml.safe_load(f)


def expect(data, path, words):
    with pytest.raises(ScenarioError) as e:
        load_scenario(data)
    assert e.value.path == path, str(e.value)
    for w in words:
        assert w in str(e.value), str(e.value)


@pytest.mark.parametrize("name", ["hardware_2r5t.yaml", "sim_5r6t.yaml", "sim_10r12t.yaml"])
def test_shipped_scenarios_load(name):
    sc = load_scenario(os.path.join(CONFIG, name))
    assert sc.robots and sc.links
    for r in sc.robots:
        sc.make_agent(r)


def test_hardware_template_facts(raw):
    sc = load_scenario(raw)
    assert sc.dt == 0.1 and sc.steps == 200
    assert [v.name for v in sc.robots["robot1"].variables] == ["T1", "T2", "T3", "S1"]
    assert sc.neighbours("robot1") == {"robot2": [sc.variable("T3")]}
    np.testing.assert_array_equal(sc.spec("S1").truth, [3.0, 4.0])
    assert not np.array_equal(sc.spec("S1").truth, sc.spec("S2").truth)


def test_unknown_variable_in_robot(raw):
    raw["robots"]["robot2"]["variables"][1] = "T9"
    expect(raw, "robots.robot2.variables[1]", ["unknown variable", "T9"])


def test_unknown_variable_in_sensor(raw):
    raw["robots"]["robot1"]["sensors"][0]["target"] = "T10"
    expect(raw, "robots.robot1.sensors[0].target", ["unknown variable", "T10"])


def test_sensor_on_a_variable_the_robot_does_not_estimate(raw):
    raw["robots"]["robot1"]["sensors"][0]["target"] = "T4"
    expect(raw, "robots.robot1.sensors[0].target", ["not estimated by robot1"])


def test_wrong_block_width(raw):
    raw["variables"]["T1"]["prior"]["cov"] = [[1.0, 0.0], [0.0, 1.0]]
    expect(raw, "variables.T1.prior.cov", ["4x4", "wrong block width"])


def test_non_spd_noise(raw):
    raw["robots"]["robot2"]["sensors"][3]["R"] = [[1.0, 2.0], [2.0, 1.0]]
    expect(raw, "robots.robot2.sensors[3].R", ["not positive definite"])


def test_non_symmetric_noise(raw):
    raw["models"]["target_ncv"]["Q"] = np.diag([1.0, 1, 1, 1]).tolist()
    raw["models"]["target_ncv"]["Q"][0][1] = 0.5
    expect(raw, "models.target_ncv.Q", ["not symmetric"])


def test_channel_filter_on_a_graph_with_a_loop():
    sc = load_scenario(os.path.join(CONFIG, "sim_5r6t.yaml"))
    raw = copy.deepcopy(sc.raw)
    raw["network"]["links"].append(["robot2", "robot4"])   # robot2 and robot4 share nothing ...
    raw["robots"]["robot2"]["variables"].append("T4")      # ... unless robot2 also tracks T4
    expect(raw, "network.links", ["hs_cf", "tree", "loop", "robot2", "robot4"])
    raw["fusion"]["rule"] = "hs_ci"                        # covariance intersection is fine on loops
    assert not load_scenario(raw).is_tree()


def test_the_ring_scenario_loads_with_hs_ci_and_refuses_hs_cf_naming_the_cycle():
    path = os.path.join(CONFIG, "hardware_4r8t_ring.yaml")
    sc = load_scenario(path)
    assert sc.rule == "hs_ci" and not sc.is_tree()
    raw = copy.deepcopy(sc.raw)
    raw["fusion"]["rule"] = "hs_cf"
    expect(raw, "network.links", ["hs_cf", "tree", "loop", "robot1", "robot2", "robot3", "robot4"])
    # a rule given at run time (fgddf montecarlo --rules, a node's ~rule) is refused the same way
    with pytest.raises(ScenarioError) as e:
        sc.make_agent("robot1", rule="hs_cf")
    assert "loop" in str(e.value) and "robot4" in str(e.value)
    assert sc.make_agent("robot1", rule="isolated").rule.name == "isolated"


def test_unknown_key_is_a_typo_error(raw):
    raw["network"]["sucess_prob"] = 0.5
    expect(raw, "network.sucess_prob", ["unknown key", "success_prob"])


def test_missing_required_key(raw):
    del raw["scenario"]["dt"]
    expect(raw, "scenario.dt", ["required"])


def test_a_misspelled_required_key_is_named_with_the_missing_one(raw):
    raw["models"]["target_ncv"]["typ"] = raw["models"]["target_ncv"].pop("type")
    expect(raw, "models.target_ncv.type", ["required key is missing", "'typ'"])


def test_a_key_given_twice_in_a_file_is_an_error_naming_both_lines(tmp_path):
    with open(HW) as f:
        text = f.read()
    p = tmp_path / "twice.yaml"
    p.write_text(text + "\nfusion:\n  rule: hs_ci\n")
    first = 1 + next(i for i, line in enumerate(text.splitlines()) if line.startswith("fusion:"))
    with pytest.raises(ScenarioError) as e:
        load_scenario(str(p))
    assert "key 'fusion' given twice (first on line %d)" % first in str(e.value), str(e.value)
    assert "line %d" % (len(text.splitlines()) + 2) in str(e.value), str(e.value)


def test_link_to_unknown_robot(raw):
    raw["network"]["links"] = [["robot1", "robot3"]]
    expect(raw, "network.links[0]", ["unknown robot", "robot3"])


def test_link_between_robots_sharing_nothing(raw):
    raw["robots"]["robot2"]["variables"] = ["T4", "T5", "S2"]
    raw["robots"]["robot2"]["sensors"] = [s for s in raw["robots"]["robot2"]["sensors"] if s.get("target") != "T3"]
    expect(raw, "network.links[0]", ["share no variable"])


def test_success_probability_out_of_range(raw):
    raw["network"]["success_prob"] = 1.5
    expect(raw, "network.success_prob", ["1.5 is outside [0, 1]"])
    raw["network"]["success_prob"] = -0.1
    expect(raw, "network.success_prob", ["-0.1 is outside [0, 1]"])


def test_unknown_rule(raw):
    raw["fusion"]["rule"] = "hs_xx"
    expect(raw, "fusion.rule", ["unknown value", "hs_cf", "hs_ci"])


def test_wrong_variable_kind_for_sensor(raw):
    raw["robots"]["robot1"]["sensors"][3]["bias"] = "T1"
    expect(raw, "robots.robot1.sensors[3].bias", ["is a target", "expected bias"])


def test_dim_that_contradicts_dynamics(raw):
    raw["variables"]["T2"]["dim"] = 2
    expect(raw, "variables.T2.dim", ["does not match"])


def test_bad_yaml_and_missing_file(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("scenario: [unclosed\n")
    with pytest.raises(ScenarioError, match="not valid YAML"):
        load_scenario(str(p))
    with pytest.raises(ScenarioError, match="does not exist"):
        load_scenario(str(tmp_path / "nope.yaml"))
    p.write_text("")
    with pytest.raises(ScenarioError, match="empty"):
        load_scenario(str(p))


def test_odometry_std_defaults_to_exact_odometry_and_reads_two_numbers(raw):
    assert load_scenario(copy.deepcopy(raw)).truth.robots.odometry_std == (0.0, 0.0)
    raw.setdefault("truth", {}).setdefault("robots", {})["odometry_std"] = [0.05, 0.02]
    assert load_scenario(copy.deepcopy(raw)).truth.robots.odometry_std == (0.05, 0.02)
    raw["truth"]["robots"]["odometry_std"] = [0, 1]     # integers are numbers
    assert load_scenario(raw).truth.robots.odometry_std == (0.0, 1.0)


@pytest.mark.parametrize("value, path, words", [
    ([-0.1, 0.02], "truth.robots.odometry_std", ["non-negative"]),
    ([0.1, -1e-9], "truth.robots.odometry_std", ["non-negative"]),
    ([0.1], "truth.robots.odometry_std", ["sigma_v, sigma_omega", "2 numbers"]),
    ([0.1, 0.2, 0.3], "truth.robots.odometry_std", ["2 numbers"]),
    (0.1, "truth.robots.odometry_std", ["sigma_v, sigma_omega"]),
    ("0.1 0.2", "truth.robots.odometry_std", ["sigma_v, sigma_omega"]),
    ([0.1, "x"], "truth.robots.odometry_std[1]", ["expected a number", "'x'"]),
    ([True, 0.1], "truth.robots.odometry_std[0]", ["expected a number"]),
    ([0.1, float("nan")], "truth.robots.odometry_std", ["finite"]),
    ([float("inf"), 0.1], "truth.robots.odometry_std", ["finite"]),
])
def test_bad_odometry_std_names_the_key(raw, value, path, words):
    raw.setdefault("truth", {}).setdefault("robots", {})["odometry_std"] = value
    expect(raw, path, words)
