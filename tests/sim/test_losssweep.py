"""``fgddf losssweep``: its references checked against independently coded Kalman filters, and
the missing-measurement option.

The isolated reference of the per-state table is recomputed here by covariance-form Kalman filters
written from the raw YAML (tests/oracles.py), on the same simulated measurements.
"""
import json
import os

import numpy as np
import pytest

from fgddf_ros.programs.cli import main
from fgddf_ros.scenario.loader import load_scenario
from fgddf_ros.sim.losssweep import sweep_run
from fgddf_ros.sim.recording import simulate

from oracles import OracleKF
from conftest import CONFIG

HW = os.path.join(CONFIG, "hardware_2r5t.yaml")


def test_with_missing_drops_a_seeded_fraction_and_keeps_the_truth():
    sc = load_scenario(HW)
    rec = simulate(sc, 3, steps=100)
    assert rec.with_missing(0.0) is rec
    a, b = rec.with_missing(0.3), rec.with_missing(0.3)
    total = sum(len(ms) for r in rec.measurements for ms in rec.measurements[r])
    kept = sum(len(ms) for r in a.measurements for ms in a.measurements[r])
    # binomial(total, 0.7): 5 standard deviations
    assert abs(kept - 0.7 * total) <= 5.0 * np.sqrt(total * 0.21)
    assert [[m.value.tolist() for m in ms] for ms in a.measurements["robot1"]] == \
        [[m.value.tolist() for m in ms] for ms in b.measurements["robot1"]]
    assert a.truth is rec.truth and len(a.measurements["robot2"]) == rec.steps
    for q in (-0.1, 1.0):
        with pytest.raises(ValueError, match="missing"):
            rec.with_missing(q)


def test_losssweep_isolated_reference_and_per_state_table(tmp_path):
    out = str(tmp_path / "ls")
    steps, seeds = 40, (5, 6)
    assert main(["losssweep", HW, "--rules", "hs_ci,hs_ici", "--runs", "2", "--seed", str(seeds[0]),
                 "--steps", str(steps), "--success-prob", "1", "--jobs", "1", "--missing", "0.2",
                 "--out", out]) == 0
    doc = json.load(open(os.path.join(out, "losssweep.json")))
    assert doc["missing"] == 0.2
    table = open(os.path.join(out, "table.md")).read()
    assert "Every state" in table and "| hs_ici | 1 | 0 % | robot2 | S2 |" in table
    sc = load_scenario(HW)
    raw = sc.raw
    # the isolated filters by the oracle, on the same (thinned) measurements
    sq = {}
    for seed in seeds:
        full = simulate(sc, seed, steps=steps)
        rec = full.with_missing(0.2)
        for r, rb in raw["robots"].items():
            f = OracleKF(raw, rb["variables"])
            for k in range(steps):
                f.predict()
                kept = {id(m) for m in rec.measurements[r][k]}   # the same objects, in sensor order
                for sensor, m in zip(rb["sensors"], full.measurements[r][k]):
                    if id(m) in kept:
                        f.update(sensor, m.value)
                for name in rb["variables"]:
                    v = sc.variable(name)
                    pos = list(sc.specs[v].error_components)
                    e = rec.truth[v][k + 1] - f.get(name)[0]
                    sq.setdefault((r, name), []).append(float(np.sum(e[pos] ** 2)))
    for res in doc["results"]:
        assert max(r["worst_direction_max"] for r in res["robots"].values()) <= 1.0 + 1e-9, res["rule"]
        for r, figs in res["robots"].items():
            assert set(figs["variables"]) == set(raw["robots"][r]["variables"])
            for name, v in figs["variables"].items():
                iso = v["rmse"] / v["to_isolated"]
                assert iso == pytest.approx(np.sqrt(np.mean(sq[(r, name)])), rel=1e-6), (r, name)



def test_linearized_at_the_truth_the_worst_direction_certifies_the_nonlinear_scenario():
    """sim_5r6t (bicycles, range-bearing): with every filter's Jacobians at the truth the team and
    the centralized filter share one linear system, on which an isolated robot cannot know more
    than the centralized filter (worst direction <= 1; about their own means the isolated EKFs
    score above 1 against the centralized EKF, docs/conservative.md) and HS-CF with every message
    delivered is exact (= 1). A linear scenario is the same in both modes."""
    sc = load_scenario(os.path.join(CONFIG, "sim_5r6t.yaml"))
    out = sweep_run(sc, 3, ["isolated", "hs_cf"], [1.0], [0.0], steps=60, linearize="truth")
    for r in sc.robots:
        assert out[("isolated", 1.0, 0.0)][r]["worst_direction"] <= 1.0 + 1e-9, r
        assert abs(out[("hs_cf", 1.0, 0.0)][r]["worst_direction"] - 1.0) <= 1e-6, r
    ekf = sweep_run(sc, 3, ["isolated"], [1.0], [0.0], steps=60)
    assert max(ekf[("isolated", 1.0, 0.0)][r]["worst_direction"] for r in sc.robots) > 1.0 + 1e-3
    hw = load_scenario(HW)
    a, b = (sweep_run(hw, 4, ["hs_cf"], [0.5], [0.0], steps=30, linearize=m) for m in ("mean", "truth"))
    assert a == b
    with pytest.raises(ValueError, match="linearize"):
        sweep_run(hw, 4, ["hs_cf"], [0.5], [0.0], steps=3, linearize="median")


def test_losssweep_bound_columns_are_stricter_than_the_centralized_ones(tmp_path):
    """``--bound``: per robot, the worst direction and the RMSE against the information-set bound
    (tests/sim/test_bound.py checks the bound itself). The bound never holds more than the
    centralized filter, so the worst direction against it is never smaller; with two robots and
    every message delivered each robot has all data of the step, and the two references agree."""
    out = str(tmp_path / "b")
    assert main(["losssweep", HW, "--rules", "hs_cf,hs_ci", "--runs", "2", "--steps", "40",
                 "--success-prob", "0.3,1.0", "--bound", "--jobs", "1", "--out", out]) == 0
    doc = json.load(open(os.path.join(out, "losssweep.json")))
    assert doc["bound"] is True
    for res in doc["results"]:
        for r, f in res["robots"].items():
            assert f["worst_direction_bound_max"] >= f["worst_direction_max"] - 1e-12, (res["rule"], r)
            if res["success_prob"] == 1.0:
                assert f["worst_direction_bound_max"] == pytest.approx(f["worst_direction_max"], abs=1e-9)
                assert f["rmse_shared_bound_to_centralized"] == pytest.approx(1.0, abs=1e-9)
            else:   # under loss the bound knows less than the centralized filter
                assert f["rmse_shared_bound_to_centralized"] > 1.01, (res["rule"], r)
    table = open(os.path.join(out, "table.md")).read()
    assert "worst direction / bound (max)" in table and "bound: the centralized filter" in table


def test_an_error_in_a_worker_process_ends_the_sweep_with_its_message(tmp_path, capsys):
    """A worker that raises (here a scenario error from inside the run) must not hang the
    process pool: the error pickles back to the parent, which prints it and exits 2. And a rule
    that the network refuses (hs_cf on a loop) is refused before any worker starts."""
    import subprocess
    import sys
    code = ("import fgddf_ros.programs.cli as cli\n"
            "from fgddf_ros.scenario.yaml_nodes import ScenarioError\n"
            "def boom(*a, **k):\n"
            "    raise ScenarioError('robots.robot2.sensors[0]', 'raised in a worker')\n"
            "cli.sweep_run = boom\n"
            "raise SystemExit(cli.main(['losssweep', %r, '--rules', 'hs_cf', '--runs', '2', '--jobs', '2',"
            " '--out', %r]))\n" % (os.path.join(CONFIG, "hardware_2r5t.yaml"), str(tmp_path / "a")))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, out.stdout[-2000:] + out.stderr[-2000:]
    assert "robots.robot2.sensors[0]: raised in a worker" in out.stderr, out.stderr[-2000:]
    for cmd in ("losssweep", "montecarlo"):
        assert main([cmd, os.path.join(CONFIG, "hardware_4r8t_ring.yaml"), "--rules", "hs_cf", "--runs", "2",
                     "--out", str(tmp_path / cmd)]) == 2
        err = capsys.readouterr().err
        assert "network.links: hs_cf (channel filters) needs a tree network" in err and "hs_ici" in err, err
        assert not os.path.exists(str(tmp_path / cmd))   # refused before anything ran


def test_the_offline_demo_refuses_the_options_it_would_ignore(capsys):
    """``make demo DEMO_ARGS="--offline ..."``: options of the ROS demo are named, not ignored."""
    from fgddf_ros.programs import demo
    with pytest.raises(SystemExit) as e:
        demo.main(["--offline", "--rule", "hs_ici", "--out", "/nonexistent/out"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "--rule, --out apply to the ROS demo only" in err, err
