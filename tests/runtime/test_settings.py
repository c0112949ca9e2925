"""What a team must share, compared by name (fgddf_ros.runtime.settings)."""
from fgddf_ros.runtime.settings import TEAM_SETTINGS, settings_mismatch

OURS = {"robot": "robot1", "neighbours": ["robot2"], "scenario_name": "hw", "dt": 0.1, "start_time": 0.0,
        "team_key": False, "fusion_message_md5": "a" * 32, "fusion_ack_md5": "b" * 32, "rule": "hs_cf"}


def peer(**changes):
    d = dict(OURS, robot="robot2", neighbours=["robot1", "robot3"])
    d.update(changes)
    return d


def test_a_neighbour_of_the_same_team_differs_in_nothing_that_matters():
    assert settings_mismatch(OURS, peer(rule="hs_ci", seed=4, start_time=1e-9), "robot2") == []


def test_each_team_setting_that_differs_is_named_with_both_values():
    for key, value in [("fusion_message_md5", "c" * 32), ("fusion_ack_md5", "d" * 32), ("dt", 0.2),
                       ("start_time", 1.8e9), ("team_key", True)]:
        diff = settings_mismatch(OURS, peer(**{key: value}), "robot2")
        assert diff == ["%s: %s, here %s" % (key, value, OURS[key])], diff
    assert set(TEAM_SETTINGS) == {"fusion_message_md5", "fusion_ack_md5", "dt", "start_time", "team_key"}


def test_an_older_node_without_the_md5_fields_is_named_as_such():
    old = {k: v for k, v in peer().items() if not k.endswith("_md5")}
    diff = settings_mismatch(OURS, old, "robot2")
    assert len(diff) == 2 and all("missing (an older fgddf_ros?)" in x for x in diff), diff


def test_another_scenarios_links_are_named():
    diff = settings_mismatch(OURS, peer(neighbours=["robot3"], scenario_name="other"), "robot2")
    assert diff == ["neighbours: ['robot3'], without robot1 (scenario other, here hw)"], diff
    diff = settings_mismatch(OURS, peer(robot="robot9"), "robot2")
    assert diff == ["robot: robot9, expected robot2"], diff
    assert settings_mismatch(OURS, peer(neighbours="robot1"), "robot2")   # not a list
