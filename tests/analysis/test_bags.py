"""Committed bags (bags/): regression against oracles computed here from each bag's own
measurements, replay equivalence, error handling, and evaluation without ROS.

Oracles: covariance-form Kalman filters (tests/oracles.OracleKF), one
isolated per robot and one centralized, fed exactly the measurements the nodes used at
each step (as listed in the recorded Estimate messages); truth = the recorded motion
capture (targets) and the scenario's true biases.

Stated factors (single 20 s runs, so errors are noisy: in this scenario even the
centralized filter can be worse than an isolated robot on a bias in one run):
* every state's RMSE <= F x max(isolated oracle, centralized oracle) and every target's
  <= F x the centralized oracle's, F = 1.35 for HS-CF and 1.75 for HS-CI (HS-CI discounts
  the common target and, through its conditional, the robots' biases: in the 20-run Monte
  Carlo of ``make demo DEMO_ARGS=--offline`` S2 is 1.24x centralized on average, a single
  recorded run reached 1.87x - 1.34x its isolated oracle -, so biases are bounded by the
  isolated oracle only);
* the shared target T3: the two robots' RMSE sum below the isolated oracles' sum, and each
  robot within 1.05x its isolated oracle (under loss HS-CF fuses mostly by CI: a recorded
  p = 0.5 run gave robot 2 0.983 against its isolated 0.960, robot 1 1.012 against 1.428);
* NEES not over-confident: the run-average position NEES <= chi2_2(97.5 %) = 7.38 (a bound
  that holds for correlated steps) and >= 95 % of steps below chi2_2(99 %) = 9.21.
"""
import glob
import os
import subprocess
import sys

import numpy as np
import pytest
from scipy.stats import chi2

from fgddf_ros.analysis.bagio import BagError, read_bag
from fgddf_ros.engine import Kind
from fgddf_ros.programs.cli import main as fgddf
from fgddf_ros.analysis.evaluate import evaluate_bag, scenario_of
from fgddf_ros.analysis.truth import from_bag_data
from fgddf_ros.analysis.replay import REPLAY_RTOL, check_replay, rerun, scaled_difference

from conftest import CONFIG, NO_ROS_PRELUDE, ROOT
from oracles import OracleKF

BAGS = sorted(glob.glob(os.path.join(ROOT, "bags", "*.bag")))


def test_the_committed_bags_are_there():
    names = {os.path.basename(b) for b in BAGS}
    assert names == {"hardware_hs_cf_p1.0.bag", "hardware_hs_cf_p0.5.bag", "hardware_hs_ci_p1.0.bag",
                     "hardware_hs_ci_p0.5.bag"}
    for b in BAGS:
        assert os.path.getsize(b) < 5e6


def _sensor(raw, robot, m):
    for s in raw["robots"][robot]["sensors"]:
        names = ([s["target"]] if s["type"] == "biased_position" else []) + [s["bias"]]
        if s["type"] == m.sensor and names == list(m.variables):
            return s
    raise KeyError(m.sensor)


def oracle_rmse(bag, sc):
    """RMSE of the isolated and centralized oracles per (robot, state), on the bag's steps."""
    raw = sc.raw
    meas = {r: {m.key: m for m in bag.measurements[r]} for r in bag.robots}
    recs = {r: {e.step: e for e in bag.estimates[r]} for r in bag.robots}
    steps = sorted(set.intersection(*[set(v) for v in recs.values()]))
    truth = from_bag_data(bag)
    cen = OracleKF(raw, list(raw["variables"]))
    iso = {r: OracleKF(raw, raw["robots"][r]["variables"]) for r in bag.robots}
    sq = {}
    for k in steps[1:]:
        cen.predict()
        for f in iso.values():
            f.predict()
        for r in bag.robots:
            for key in recs[r][k].measurements:
                m = meas[r][key]
                s = dict(_sensor(raw, r, m))
                s["R"] = np.diag(np.asarray(m.cov).reshape(2, 2)).tolist()
                iso[r].update(s, m.value)
                cen.update(s, m.value)
        for r in bag.robots:
            for name in raw["robots"][r]["variables"]:
                v = sc.variable(name)
                t = truth.at(sc, v, np.array([recs[r][k].stamp]))[0]
                if not np.isfinite(t).all():
                    continue
                pos = list(sc.specs[v].position)
                for which, f in (("isolated", iso[r]), ("centralized", cen)):
                    sq.setdefault((which, r, name), []).append(np.sum((t - f.get(name)[0][pos]) ** 2))
    return {k: float(np.sqrt(np.mean(v))) for k, v in sq.items()}


@pytest.fixture(scope="module", params=BAGS, ids=[os.path.basename(b) for b in BAGS])
def bag_case(request):
    bag = read_bag(request.param)
    sc = scenario_of(bag)
    summary, series, _ = evaluate_bag(request.param)
    return request.param, bag, sc, summary, series, oracle_rmse(bag, sc)


FACTOR = {"hs_cf": 1.35, "hs_ci": 1.75}


def test_regression_against_oracles(bag_case):
    path, bag, sc, summary, series, orc = bag_case
    for r, rr in summary["robots"].items():
        # under loss hs_cf fuses a lost step's successor by CI (docs/conservative.md): HS-CI's bound
        f = FACTOR["hs_ci" if rr["rule"] == "hs_cf" and bag.settings[r].success_prob < 1 else rr["rule"]]
        for name, d in rr["variables"].items():
            iso, cen = orc[("isolated", r, name)], orc[("centralized", r, name)]
            if sc.variable(name).kind is Kind.TARGET:
                assert d["rmse"] <= f * cen, (r, name, d["rmse"], cen)
            assert d["rmse"] <= f * max(iso, cen), (r, name, d["rmse"], iso, cen)
    # the shared target: the team is better than isolation, and no robot much worse
    t3 = [(rr["variables"]["T3"]["rmse"], orc[("isolated", r, "T3")]) for r, rr in summary["robots"].items()]
    assert sum(x for x, _ in t3) < sum(i for _, i in t3), t3
    assert all(x <= 1.05 * i for x, i in t3), t3


def test_nees_is_not_overconfident(bag_case):
    path, bag, sc, summary, series, orc = bag_case
    for r, rr in summary["robots"].items():
        for name, d in rr["variables"].items():
            assert d["nees_mean"] <= chi2.ppf(0.975, 2), (r, name, d["nees_mean"])
            ne = series[r]["variables"][name]["nees"]
            ne = ne[np.isfinite(ne)]
            assert np.mean(ne <= chi2.ppf(0.99, 2)) >= 0.95, (r, name)


def test_replay_equivalence(bag_case):
    """The engine, fed a robot's recorded inputs, recomputes every recorded estimate and every
    outgoing fusion message to REPLAY_RTOL = 1e-9 (scaled: max|a - b| / max(1, max|b|)), on a
    machine, CPU or BLAS build that did not record the bag.

    Why that tolerance holds. Let eps = 2.2e-16 and n <= 10 the state size. (1) Every linear-
    algebra step (Cholesky, triangular solves, products) is backward stable: relative error
    <= c n eps, c ~ 10, i.e. ~2e-14 per step. (2) The HS-CI weight is solved to machine
    precision (CI_WEIGHT_TOL = 4 eps); its residual error is the rounding of J'(omega),
    |d omega| <~ n eps sum|t_i| / sum t_i^2, and changes the fused information by
    |d omega| * ||Lambda_in - Lambda_own|| <= 2 |d omega| ||Lambda|| (relative ~1e-14 for the
    well-separated estimates here). (3) The filter forgets a perturbation geometrically
    (stable prediction and update), so the accumulated relative deviation is the per-step
    one times a gain G = 1 / (1 - rho) that stays below 1e3 for these 0.1 s steps. Bound:
    (2e-14 + 2e-14) * 1e3 = 4e-11, a 25x margin under 1e-9. The old 1e-8 stopping rule on
    omega broke (2): |d omega| up to 1e-8, i.e. differences of 5e-9 as measured on a second
    machine. Measured with the machine-precision solver (both stacks): below 1e-12.
    """
    path, bag, sc, summary, series, orc = bag_case
    for robot, c in check_replay(bag, sc).items():
        assert c.steps > 150 and c.messages > 150, c.line()
        assert c.scaled <= REPLAY_RTOL, c.line()
    # the team re-run with the recorded settings (same drop seed) gives the same estimates. That needs
    # a live run that lost nothing to timing (a message after its step is not fused live but is on the
    # ideal network; a node that came up after the start time catches up without sending): the
    # committed bags are recorded so (tools/record_bags.sh; re-record if this fails)
    timing = {k: n for link in summary["links"].values() for k, n in link["not_fused"].items() if k != "dropped"}
    caught_up = [(r, e.step) for r in bag.robots for e in bag.estimates[r] if e.step >= 1 and e.sent == []]
    assert not timing and not caught_up, (timing, caught_up[:5])
    est, _, _ = rerun(bag, sc)
    last = min(bag.estimates[r][-1].step for r in bag.robots)   # the re-run ends with the first robot
    for robot in bag.robots:
        rec = {e.step: e for e in bag.estimates[robot]}
        assert [e.step for e in est[robot]] == sorted(k for k in rec if k <= last)
        worst = max(scaled_difference(e.mean, rec[e.step].mean) for e in est[robot])
        assert worst <= REPLAY_RTOL, (robot, worst)


def test_recorded_settings_and_drops_match_the_file_name(bag_case):
    path, bag, sc, summary, series, orc = bag_case
    rule = "hs_cf" if "hs_cf" in path else "hs_ci"
    p = 0.5 if "p0.5" in path else 1.0
    for robot, st in bag.settings.items():
        assert st.rule == rule and st.success_prob == p and st.seed == 1
    for link in summary["links"].values():
        frac = link["fused"] / link["messages"]
        # p = 1: all but possibly the last (the robots stop one after the other)
        assert (0.35 < frac < 0.65) if p == 0.5 else link["fused"] >= link["messages"] - 1
        assert set(link["not_fused"]) <= {"dropped", "stale", "late"}


def test_replay_cli_with_other_settings(tmp_path):
    src = [b for b in BAGS if "hs_cf_p1.0" in b][0]
    assert fgddf(["replay", src, "--out", str(tmp_path / "same")]) == 0
    assert fgddf(["replay", src, "--rule", "hs_ci", "--success-prob", "0.5", "--seed", "3",
                  "--out", str(tmp_path / "other")]) == 0
    import json
    s = json.loads((tmp_path / "other" / "summary.json").read_text())[0]
    assert s["robots"]["robot1"]["rule"] == "hs_ci" and s["robots"]["robot1"]["omega_mean"] is not None
    # the re-run team against the bag's centralized filter: HS-CI stays within it
    assert all(s["centralized"][r]["worst_direction_max"] <= 1 + 1e-6 and s["centralized"][r]["steps"] > 100
               for r in ("robot1", "robot2")), s["centralized"]
    assert (tmp_path / "other" / "errors.png").stat().st_size > 0


def _foreign_bag(path):
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS1_NOETIC)
    String = ts.types["std_msgs/msg/String"]
    with Writer(path) as w:
        c = w.add_connection("/chatter", "std_msgs/msg/String", typestore=ts)
        w.write(c, 1, ts.serialize_ros1(String(data="hello"), "std_msgs/msg/String"))


def test_truncated_empty_and_foreign_bags_give_clear_errors(tmp_path, capsys):
    good = open(BAGS[0], "rb").read()
    cases = {"truncated.bag": good[: len(good) // 3], "empty.bag": b"", "garbage.bag": b"not a bag at all\n" * 10}
    for name, data in cases.items():
        (tmp_path / name).write_bytes(data)
    _foreign_bag(str(tmp_path / "foreign.bag"))
    expect = {"truncated.bag": "cannot read bag", "empty.bag": "is empty", "garbage.bag": "cannot read bag",
              "foreign.bag": "no fgddf_ros topics", "missing.bag": "does not exist"}
    for name, words in expect.items():
        with pytest.raises(BagError, match=words):
            read_bag(str(tmp_path / name))
        assert fgddf(["evaluate", str(tmp_path / name), "--out", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err
        assert "fgddf: error:" in err and words in err and "Traceback" not in err


def test_evaluation_runs_where_rospy_cannot_be_imported(tmp_path):
    code = NO_ROS_PRELUDE + r"""
from fgddf_ros.programs.cli import main
rc = main(['evaluate'] + sys.argv[2:] + ['--out', sys.argv[1]])
assert not [m for m in sys.modules if m.split('.')[0] in ('rospy', 'rosbag', 'genpy')]
sys.exit(rc)
"""
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path)] + BAGS, capture_output=True, text=True,
                         timeout=300, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "hardware_hs_ci_p0.5.bag" in out.stdout and "RMSE" in out.stdout
    assert (tmp_path / "errors.png").stat().st_size > 0 and (tmp_path / "lambda_omega.png").stat().st_size > 0


def _copy_without(src, dst, drop_prefix):
    """A copy of bag ``src`` without the topics under ``drop_prefix`` (as recorded by a robot
    without the motion-capture topics)."""
    from rosbags.rosbag1 import Reader, Writer
    from fgddf_ros.analysis.bagio import _msgdef_text
    with Reader(src) as r, Writer(dst) as w:
        out = {}
        for c in r.connections:
            if not c.topic.startswith(drop_prefix):
                out[c.id] = w.add_connection(c.topic, c.msgtype, msgdef=_msgdef_text(c), md5sum=c.digest,
                                             callerid=c.ext.callerid, latching=c.ext.latching)
        for c, t, raw in r.messages():
            if c.id in out:
                w.write(out[c.id], t, raw)


def test_evaluate_with_an_external_truth_file(tmp_path, capsys):
    """A bag recorded without the motion-capture topics: evaluate says in one line that the
    targets have no truth; --truth (CSV by body name, JSON by variable name, or the original
    bag) restores exactly the RMSE computed from the bag's own motion capture."""
    import json
    src = [b for b in BAGS if "hs_cf_p1.0" in b][0]
    bare = str(tmp_path / "bare.bag")
    _copy_without(src, bare, "/vrpn_client_node/")
    full, _, sc = evaluate_bag(src)
    assert fgddf(["evaluate", bare, "--out", str(tmp_path / "o0")]) == 0
    out = capsys.readouterr().out
    lines = [ln for ln in out.splitlines() if ln.startswith("no truth for")]
    assert len(lines) == 1 and "T3" in lines[0] and "--truth" in lines[0], out
    # no target has a truth: no empty error figure (nor matplotlib's empty-legend warning), and the
    # list of written files says so
    assert not (tmp_path / "o0" / "errors.png").exists() and "errors.png not written" in out, out
    assert "wrote %s/{summary.json, lambda_omega.png}" % (tmp_path / "o0") in out, out
    s0 = json.loads((tmp_path / "o0" / "summary.json").read_text())[0]
    assert "T3" in s0["no_truth"] and "T3" not in s0["robots"]["robot1"]["variables"]
    bag = read_bag(src)
    body_of = {body: v.name for v, body in sc.vicon.bodies.items()}
    with open(tmp_path / "truth.csv", "w") as f:
        f.write("time,name,x,y\n")
        for body, (t, xy) in bag.mocap.items():
            for ti, p in zip(t, xy):
                f.write("%.9f,%s,%.17g,%.17g\n" % (ti, body, p[0], p[1]))
    by_var = {body_of[b]: [[float(ti), float(p[0]), float(p[1])] for ti, p in zip(t, xy)]
              for b, (t, xy) in bag.mocap.items() if b in body_of}
    (tmp_path / "truth.json").write_text(json.dumps(by_var))
    for name in ("truth.csv", "truth.json", src):
        od = tmp_path / ("o_" + os.path.basename(name))
        assert fgddf(["evaluate", bare, "--truth", str(tmp_path / name), "--out", str(od)]) == 0
        assert "no truth for" not in capsys.readouterr().out
        s = json.loads((od / "summary.json").read_text())[0]
        for r, rr in full["robots"].items():
            for v, d in rr["variables"].items():
                assert abs(s["robots"][r]["variables"][v]["rmse"] - d["rmse"]) <= 1e-9 * d["rmse"], (name, r, v)
    (tmp_path / "bad.csv").write_text("t,body,x,y\n1,a,2,3\n")
    assert fgddf(["evaluate", bare, "--truth", str(tmp_path / "bad.csv"), "--out", str(tmp_path / "ob")]) == 2
    err = capsys.readouterr().err
    assert "missing time, name" in err and "Traceback" not in err


def test_a_garbled_settings_message_is_counted_and_the_valid_settings_stay():
    """A string on /robot1/settings that is not a node's settings (garbled YAML, a list, a field out
    of range) does not make the bag unreadable: counted per robot, the last valid settings kept."""
    from types import SimpleNamespace

    import yaml as _yaml

    from fgddf_ros.analysis.bagio import BagData, _collect
    from fgddf_ros.runtime.node_settings import NodeSettings
    from fgddf_ros.scenario.loader import load_scenario
    sc = load_scenario(os.path.join(CONFIG, "hardware_2r5t.yaml"))
    good = NodeSettings.for_robot(sc, "robot1", seed=7).to_dict()
    out = BagData("test.bag")
    _collect(out, "/robot1/settings", "std_msgs/msg/String", SimpleNamespace(data=_yaml.safe_dump(good)))
    bad_range = dict(good, success_prob=1.5)
    for data in ("{unclosed: [", "- just\n- a list\n", _yaml.safe_dump(bad_range)):
        _collect(out, "/robot1/settings", "std_msgs/msg/String", SimpleNamespace(data=data))
    assert out.settings_rejected == {"robot1": 3}
    assert out.settings["robot1"].seed == 7 and len(out.settings_history["robot1"]) == 1
