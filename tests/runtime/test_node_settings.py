"""A fusion node's settings as one typed, frozen record (fgddf_ros.runtime.node_settings).

Expected values are those the documentation states (the fusion node's docstring, docs/ros.md,
README: ``~latency`` 0.3 dt, ``~sensor_min_period`` 0.5 dt, ``~late_margin`` 0, ``~seed`` 0,
``~start_time`` 0, ``~clock_offset`` 0, ``~check_publisher`` true with ``/{robot}/fusion``; rule,
scheme and success probability the scenario's), and for old bags what those nodes did (HS-CF fell
back to CI before ``fusion.cf_fallback``; no step was processed early before
``~sensor_min_period``; every node started at step 0 before the team grid).
"""
import dataclasses
import glob
import os
import xml.etree.ElementTree as ET

import pytest
import yaml

from fgddf_ros.runtime.node_settings import (OLD_BAG_VALUES, PARAMETERS, REQUIRED, NodeSettings, SettingsError,
                                             field_default)
from fgddf_ros.runtime.robot import RobotRuntime
from fgddf_ros.runtime.settings import settings_mismatch
from fgddf_ros.scenario.loader import load_scenario
from fgddf_ros.scenario.spec import ProbabilityError, probability

from conftest import CONFIG, ROOT

HW = os.path.join(CONFIG, "hardware_2r5t.yaml")


@pytest.fixture(scope="module")
def sc():
    return load_scenario(HW)


def test_defaults_are_the_documented_ones(sc):
    st = NodeSettings.for_robot(sc, "robot1")
    assert (st.robot, st.scenario_name, st.dt, st.neighbours) == ("robot1", sc.name, sc.dt, ("robot2",))
    assert (st.rule, st.conservative, st.cf_fallback, st.ci_criterion, st.success_prob) == (
        sc.fusion.rule, sc.fusion.conservative, sc.fusion.cf_fallback, sc.fusion.ci_criterion,
        sc.network.success_prob)
    assert st.latency == pytest.approx(0.3 * sc.dt) and st.sensor_min_period == pytest.approx(0.5 * sc.dt)
    assert (st.seed, st.start_time, st.late_margin, st.clock_offset) == (0, 0.0, 0.0, 0.0)
    assert (st.check_publisher, st.publisher_pattern, st.team_key) == (True, "/{robot}/fusion", False)
    assert (st.start_step, st.incarnation) == (0, 0)
    # None is the default, as an unset parameter
    assert NodeSettings.for_robot(sc, "robot1", rule=None, latency=None, seed=None) == st


def test_values_given_are_kept_and_typed(sc):
    st = NodeSettings.for_robot(sc, "robot2", rule="hs_ci", success_prob=1, seed=3.0, latency=0, start_time=5)
    assert st.rule == "hs_ci" and st.success_prob == 1.0 and isinstance(st.success_prob, float)
    assert st.seed == 3 and isinstance(st.seed, int)
    assert st.latency == 0.0 and st.start_time == 5.0 and isinstance(st.start_time, float)


def test_the_record_is_frozen(sc):
    st = NodeSettings.for_robot(sc, "robot1")
    with pytest.raises(dataclasses.FrozenInstanceError):
        st.rule = "hs_ci"
    assert dataclasses.replace(st, rule="hs_ci").rule == "hs_ci" and st.rule == sc.fusion.rule


@pytest.mark.parametrize("field, value, words", [
    ("success_prob", 1.5, "outside [0, 1]"), ("success_prob", -0.1, "outside [0, 1]"),
    ("success_prob", "0.5", "number"), ("success_prob", float("nan"), "finite"),
    ("latency", 0.2, "<= 0.1"), ("latency", -0.01, ">= 0"), ("late_margin", 0.11, "<= 0.1"),
    ("sensor_min_period", 0.5, "<= 0.1"), ("clock_offset", 11.0, "<= 10"), ("clock_offset", -11.0, ">= -10"),
    ("start_time", -1.0, ">= 0"), ("seed", -1, ">= 0"), ("seed", 1.5, "integer"), ("seed", True, "integer"),
    ("rule", "hs_xx", "unknown"), ("conservative", "some", "unknown"), ("cf_fallback", "mean", "unknown"), ("cf_resend", "some", "unknown"),
    ("ci_criterion", "det", "unknown"), ("check_publisher", "false", "true or false"),
    ("publisher_pattern", "/{name}/fusion", "pattern"), ("publisher_pattern", "", "non-empty"),
    ("team_key", 1, "true or false"), ("start_step", -2, ">= 0"), ("incarnation", 0.5, "integer"),
])
def test_an_invalid_value_is_an_error_naming_the_field(sc, field, value, words):
    with pytest.raises(SettingsError) as e:
        NodeSettings.for_robot(sc, "robot1", **{field: value})
    assert e.value.field == field and str(e.value).startswith(field + ": ") and words in str(e.value), str(e.value)


def test_what_the_scenario_sets_is_checked_too(sc):
    base = NodeSettings.for_robot(sc, "robot1")
    for field, value in [("dt", 0.0), ("robot", ""), ("neighbours", "robot2"), ("scenario_name", None)]:
        with pytest.raises(SettingsError) as e:
            dataclasses.replace(base, **{field: value})
        assert e.value.field == field, str(e.value)
    with pytest.raises(SettingsError) as e:
        NodeSettings.for_robot(sc, "robot9")
    assert e.value.field == "robot" and "robot9" in str(e.value)
    with pytest.raises(TypeError, match="dt"):
        NodeSettings.for_robot(sc, "robot1", dt=0.2)   # the scenario's, not given


def test_round_trip_through_the_published_yaml(sc):
    for st in (NodeSettings.for_robot(sc, "robot1"),
               NodeSettings.for_robot(sc, "robot2", rule="hs_ici", conservative="none", success_prob=0.25, seed=7,
                                      start_time=1.8e9, latency=0.05, late_margin=0.01, sensor_min_period=0.0,
                                      clock_offset=-0.05, check_publisher=False, publisher_pattern="/x/{robot}",
                                      team_key=True, start_step=12, incarnation=4242)):
        d = st.to_dict()
        assert isinstance(d["neighbours"], list)
        assert NodeSettings.from_message(d) == st
        assert NodeSettings.from_message(yaml.safe_load(yaml.safe_dump(d, sort_keys=False))) == st


def test_the_published_keys_are_those_the_old_readers_know(sc):
    d = NodeSettings.for_robot(sc, "robot1").to_dict()
    # the keys the node published before the record (less the message's extras: scenario, md5s, digest),
    # and cf_resend since (issue 29; older bags read as "none")
    assert set(d) == {"robot", "scenario_name", "rule", "conservative", "cf_fallback", "cf_resend", "ci_criterion",
                      "success_prob", "seed", "start_time", "dt", "start_step", "incarnation", "clock_offset",
                      "latency", "late_margin", "sensor_min_period", "neighbours", "check_publisher",
                      "publisher_pattern", "team_key"}
    # the team check reads them by key: two robots of one team agree
    other = NodeSettings.for_robot(sc, "robot2").to_dict()
    assert settings_mismatch(d, other, "robot2") == [] and settings_mismatch(other, d, "robot1") == []
    # extra keys of the message are not settings
    msg = dict(d, scenario_yaml="scenario: {}", fusion_message_md5="a" * 32, fusion_digest="0" * 16)
    assert NodeSettings.from_message(msg) == NodeSettings.from_message(d)


#: what the first fusion nodes published (besides the scenario's YAML)
FIRST_KEYS = ("robot", "scenario_name", "rule", "conservative", "success_prob", "seed", "start_time", "dt",
              "latency", "late_margin", "neighbours")


def test_an_old_bags_settings_get_what_those_nodes_did(sc):
    new = NodeSettings.for_robot(sc, "robot1", success_prob=0.5, seed=1, start_time=100.0).to_dict()
    old = NodeSettings.from_message({k: new[k] for k in FIRST_KEYS})
    assert old.cf_fallback == "ci"             # HS-CF fell back to CI before the setting existed
    assert old.cf_resend == "none"             # and resent no marginal after a one-sided exchange
    assert old.ci_criterion is None            # not recorded: the scenario's
    assert old.sensor_min_period == 0.0        # every step processed at its time
    assert (old.start_step, old.incarnation) == (0, 0)
    assert (old.clock_offset, old.check_publisher, old.publisher_pattern, old.team_key) == (
        0.0, True, "/{robot}/fusion", False)
    assert (old.rule, old.success_prob, old.seed, old.start_time) == (new["rule"], 0.5, 1, 100.0)
    # without latency and margin: the defaults (0.3 dt, 0)
    older = NodeSettings.from_message({k: new[k] for k in FIRST_KEYS if k not in ("latency", "late_margin")})
    assert older.latency == pytest.approx(0.3 * sc.dt) and older.late_margin == 0.0
    assert set(OLD_BAG_VALUES) | set(FIRST_KEYS) | {"start_step", "incarnation", "clock_offset", "check_publisher",
                                                    "publisher_pattern", "team_key"} == set(new)


@pytest.mark.parametrize("key", REQUIRED)
def test_a_message_without_a_setting_every_node_published_names_it(sc, key):
    d = NodeSettings.for_robot(sc, "robot1").to_dict()
    del d[key]
    with pytest.raises(SettingsError) as e:
        NodeSettings.from_message(d)
    assert e.value.field == key and "missing" in str(e.value)


def test_a_message_that_is_not_a_mapping_is_an_error():
    with pytest.raises(SettingsError, match="mapping"):
        NodeSettings.from_message(["robot1"])


def test_the_committed_bags_settings_are_read_as_records():
    from fgddf_ros.analysis.bagio import read_bag
    paths = sorted(glob.glob(os.path.join(ROOT, "bags", "*.bag")))
    assert len(paths) == 4
    for path in paths:
        bag = read_bag(path)
        name = os.path.basename(path)
        for robot, st in bag.settings.items():
            assert isinstance(st, NodeSettings) and st.robot == robot
            assert st.rule == ("hs_cf" if "hs_cf" in name else "hs_ci") and st.seed == 1
            assert st.success_prob == (0.5 if "p0.5" in name else 1.0)
            assert st.cf_fallback == "ci" and st.sensor_min_period == 0.0   # recorded before both settings
            assert bag.settings_history[robot] == [st]
            assert "scenario_yaml" in bag.settings_messages[robot]


def test_the_runtime_takes_the_record(sc):
    st = NodeSettings.for_robot(sc, "robot1", success_prob=0.5, seed=4, start_time=10.0, latency=0.05,
                                late_margin=0.01, sensor_min_period=0.02, start_step=3, incarnation=9)
    rt = RobotRuntime(sc, "robot1", settings=st)
    assert rt.settings is st and rt.protocol.success_prob == 0.5
    assert (rt.start_time, rt.latency, rt.late_margin, rt.agent.step) == (10.0, 0.05, 0.01, 3)
    assert rt.agent.incarnation == 9
    # keyword construction builds the same record
    kw = RobotRuntime(sc, "robot1", success_prob=0.5, seed=4, start_time=10.0, latency=0.05, late_margin=0.01,
                      sensor_min_period=0.02, start_step=3, incarnation=9)
    assert kw.settings == st
    with pytest.raises(SettingsError, match="robot"):
        RobotRuntime(sc, "robot2", settings=st)
    with pytest.raises(TypeError):
        RobotRuntime(sc, "robot1", settings=st, seed=5)
    with pytest.raises(SettingsError, match="dt"):
        RobotRuntime(sc, "robot1", settings=dataclasses.replace(st, dt=0.2))


def test_the_success_probability_is_checked_by_one_function(capsys):
    assert probability(0, "p") == 0.0 and probability(1, "p") == 1.0
    for bad in (1.5, -1e-9, float("nan"), "0.5", True, None):
        with pytest.raises(ProbabilityError) as e:
            probability(bad, "--success-prob")
        assert e.value.name == "--success-prob" and str(e.value).startswith("--success-prob: ")
    from fgddf_ros.programs.cli import main as fgddf
    bag = sorted(glob.glob(os.path.join(ROOT, "bags", "*.bag")))[0]
    assert fgddf(["replay", bag, "--success-prob", "1.5"]) == 2
    assert "--success-prob: 1.5 is outside [0, 1]" in capsys.readouterr().err


# -- the launch files' arguments against the record -------------------------------------------
#: fields that are no launch argument, and why
NOT_LAUNCH_ARGS = {
    "scenario_name": "the scenario's (config)", "dt": "the scenario's", "neighbours": "the scenario's links",
    "cf_fallback": "the scenario's fusion.cf_fallback", "cf_resend": "the scenario's fusion.cf_resend",
    "ci_criterion": "the scenario's fusion.ci_criterion",
    "publisher_pattern": "a private parameter for impostor tests; the default suits every launch",
    "start_step": "set by the node when it starts", "incarnation": "set by the node when it starts",
}
#: fields whose launch argument has another name
LAUNCH_NAME = {"team_key": "team_key_file"}
#: fields whose default is the scenario's or a share of dt: the argument's "unset" value
UNSET = {"rule": "", "conservative": "", "success_prob": "-1", "latency": "-1", "sensor_min_period": "-1"}


def _robot_launch():
    root = ET.parse(os.path.join(ROOT, "launch", "robot.launch")).getroot()
    args = {a.get("name"): a.get("default") for a in root.findall("arg")}
    nodes = {n.get("name"): {p.get("name"): p for p in n.findall("param")} for n in root.iter("node")}
    return args, nodes


def _parse(text, like):
    if isinstance(like, bool):
        assert text in ("true", "false"), text
        return text == "true"
    return type(like)(text)


def test_robot_launch_has_an_argument_per_setting_with_the_records_default():
    args, nodes = _robot_launch()
    fusion = nodes["fusion"]
    for f in dataclasses.fields(NodeSettings):
        if f.name in NOT_LAUNCH_ARGS:
            assert LAUNCH_NAME.get(f.name, f.name) not in args, f.name
            continue
        arg = LAUNCH_NAME.get(f.name, f.name)
        assert arg in args, "robot.launch has no argument for setting %s" % f.name
        default = args[arg]
        if f.name == "robot":
            assert default is None   # required
        elif f.name == "team_key":
            assert default == "" and field_default("team_key") is False   # no key file: unsigned
        elif f.name in UNSET:
            assert default == UNSET[f.name], (f.name, default)
            assert field_default(f.name) is None   # no default of its own: the scenario's or a share of dt
            cond = fusion[f.name].get("if")   # the parameter is set only when the argument is
            assert "arg('%s')" % arg in cond and ("!= -1" if UNSET[f.name] == "-1" else "!= ''") in cond, cond
        else:
            assert _parse(default, field_default(f.name)) == field_default(f.name), (f.name, default)
        if f.name in PARAMETERS or f.name == "robot":
            assert fusion[f.name].get("value") == "$(arg %s)" % arg, f.name
    # the Vicon node's rate limit has the same name, and the former name is passed on (deprecated)
    vicon = nodes["vicon"]
    assert vicon["sensor_min_period"].get("value") == "$(arg sensor_min_period)"
    root = ET.parse(os.path.join(ROOT, "launch", "robot.launch")).getroot()
    assert args["min_period"] == "-1" and "deprecated" in root.find("arg[@name='min_period']").get("doc")
    for node in (fusion, vicon):
        assert node["min_period"].get("value") == "$(arg min_period)"


def test_the_generated_experiment_passes_robot_launch_its_defaults():
    from fgddf_ros.ros.launchgen import ARGS, ROBOT_ARGS
    robot_args, _ = _robot_launch()
    gen = {name: default for name, default, _ in ARGS}
    for name in ROBOT_ARGS:
        assert name in gen and name in robot_args, name
        if name == "start_time":
            assert gen[name] is None   # required: the team's grid, the same for every robot
        elif name not in ("output",):   # the experiment logs to files, a robot alone to the screen
            assert gen[name] == robot_args[name], (name, gen[name], robot_args[name])


def test_one_name_for_the_early_processing_window():
    pkg = os.path.join(ROOT, "fgddf_ros")
    for d, _, files in os.walk(pkg):
        for f in files:
            if f.endswith(".py"):
                assert "early_window" not in open(os.path.join(d, f)).read(), f
