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

