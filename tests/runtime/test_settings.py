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


def test_the_fusion_digest_names_the_entry_of_a_config_that_is_not_the_teams():
    """Two loads of one file agree; a robot1 whose target sensor has an R 100 times too small, or
    another rule, differs by exactly that entry (the oracle: the edit made here)."""
    import copy
    import os

    from conftest import CONFIG
    from fgddf_ros.runtime.settings import fusion_digest
    from fgddf_ros.scenario.loader import load_scenario
    path = os.path.join(CONFIG, "hardware_2r5t.yaml")
    sc = load_scenario(path)
    d0, e0 = fusion_digest(sc, "hs_cf", "conditional")
    assert fusion_digest(load_scenario(path), "hs_cf", "conditional") == (d0, e0)
    raw = copy.deepcopy(sc.raw)
    raw["robots"]["robot1"]["sensors"][2]["R"] = [0.01, 0.1]
    d1, e1 = fusion_digest(load_scenario(raw), "hs_cf", "conditional")
    assert d1 != d0 and sorted(k for k in e0 if e0[k] != e1[k]) == ["robots.robot1.sensors"]
    ours = dict(OURS, fusion_digest=d0, fusion_digest_entries=e0)
    diff = settings_mismatch(ours, peer(fusion_digest=d1, fusion_digest_entries=e1), "robot2")
    assert diff == ["fusion_digest: differs in robots.robot1.sensors"], diff
    d2, e2 = fusion_digest(sc, "hs_ci", "conditional")
    assert sorted(k for k in e0 if e0[k] != e2[k]) == ["fusion"]
    assert settings_mismatch(ours, peer(), "robot2") == ["fusion_digest: missing (an older fgddf_ros?)"]
