"""The fusion node's settings from its private parameters (fgddf_ros.ros.params.node_settings),
on a stand-in parameter server: every field a ``~<name>`` parameter, errors naming the parameter,
and the Vicon node's former ``~min_period`` read with a deprecation warning."""
import os

import pytest

from conftest import CONFIG, require_ros

require_ros()

from fgddf_ros.ros import params  # noqa: E402
from fgddf_ros.runtime.node_settings import NodeSettings  # noqa: E402
from fgddf_ros.scenario.loader import load_scenario  # noqa: E402


@pytest.fixture
def server(monkeypatch):
    """``{name: value}`` of the private parameters (without ``~``); warnings in ``server["_warned"]``."""
    values, warned = {}, []
    monkeypatch.setattr(params.rospy, "has_param", lambda key: key[1:] in values)
    monkeypatch.setattr(params.rospy, "get_param", lambda key: values[key[1:]])
    monkeypatch.setattr(params.rospy, "resolve_name", lambda key: "/robot1/fusion/" + key[1:])
    monkeypatch.setattr(params.rospy, "logwarn", warned.append)
    return values, warned


@pytest.fixture(scope="module")
def sc():
    return load_scenario(os.path.join(CONFIG, "hardware_2r5t.yaml"))


def test_unset_parameters_are_the_records_defaults(server, sc):
    assert params.node_settings(sc, "robot1") == NodeSettings.for_robot(sc, "robot1")


def test_each_parameter_sets_its_field(server, sc):
    values, _ = server
    values.update({"rule": "hs_ci", "success_prob": 0.5, "seed": 3, "start_time": 12.0, "latency": 0.05,
                   "late_margin": 0.01, "sensor_min_period": 0.0, "clock_offset": 0.02, "check_publisher": False,
                   "publisher_pattern": "/{robot}/f"})
    st = params.node_settings(sc, "robot1", team_key=True)
    assert (st.rule, st.success_prob, st.seed, st.start_time, st.latency, st.late_margin, st.sensor_min_period,
            st.clock_offset, st.check_publisher, st.publisher_pattern, st.team_key) == (
        "hs_ci", 0.5, 3, 12.0, 0.05, 0.01, 0.0, 0.02, False, "/{robot}/f", True)


@pytest.mark.parametrize("name, value, words", [("success_prob", 1.5, "1.5 is outside [0, 1]"),
                                                ("sensor_min_period", 0.2, "<= 0.1"),
                                                ("rule", "hs_xx", "unknown"), ("seed", 2.5, "integer")])
def test_an_invalid_parameter_is_named(server, sc, name, value, words):
    values, _ = server
    values[name] = value
    with pytest.raises(params.ParamError) as e:
        params.node_settings(sc, "robot1")
    assert str(e.value).startswith("parameter /robot1/fusion/%s: " % name) and words in str(e.value), str(e.value)


def test_the_former_name_of_sensor_min_period_is_read_with_a_warning(server, sc):
    values, warned = server
    values["min_period"] = 0.03
    assert params.node_settings(sc, "robot1").sensor_min_period == 0.03
    assert params.number("sensor_min_period", 0.05, 0.0, old="min_period") == 0.03   # the Vicon node's
    assert len(warned) == 2 and all("min_period is deprecated" in w and "sensor_min_period" in w for w in warned)
    values["sensor_min_period"] = 0.04
    with pytest.raises(params.ParamError, match="deprecated name"):
        params.node_settings(sc, "robot1")
