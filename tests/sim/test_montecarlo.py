"""Monte Carlo path: reproducibility, statistical sanity on linear cases, the CLI."""
import json
import os
import subprocess
import sys

import numpy as np

from fgddf_ros.programs.cli import main as fgddf
from fgddf_ros.analysis.runkey import RunKey
from fgddf_ros.sim.montecarlo import aggregate, run_once
from fgddf_ros.scenario.loader import load_scenario

from conftest import CONFIG


def linear_scenario(static=False):
    """Two robots, two targets (one shared), a bias each; truth drawn from the filter's own
    model (consistent by construction), so NEES must follow its chi-square law."""
    dyn = {"type": "static", "dim": 2} if static else {"type": "constant_velocity", "Q": 0.01}
    return {
        "scenario": {"name": "linear_check", "dt": 0.1, "steps": 40},
        "models": {"tgt": dyn, "bias": {"type": "static", "dim": 2}},
        "variables": {
            "A": {"kind": "target", "dynamics": "tgt", "prior": {"mean": 0.0, "cov": 4.0}},
            "B": {"kind": "target", "dynamics": "tgt", "prior": {"mean": 1.0, "cov": 4.0}},
            "C": {"kind": "target", "dynamics": "tgt", "prior": {"mean": -1.0, "cov": 4.0}},
            "S1": {"kind": "bias", "dynamics": "bias", "prior": {"mean": [1.0, 1.0], "cov": 1.0}},
            "S2": {"kind": "bias", "dynamics": "bias", "prior": {"mean": [0.0, 0.5], "cov": 1.0}},
        },
        "robots": {
            "r1": {"variables": ["A", "B", "S1"], "sensors": [
                {"type": "biased_position", "target": "A", "bias": "S1", "R": [0.5, 1.0]},
                {"type": "biased_position", "target": "B", "bias": "S1", "R": [0.5, 1.0]},
                {"type": "bias", "bias": "S1", "R": [2.0, 2.0]}]},
            "r2": {"variables": ["B", "C", "S2"], "sensors": [
                {"type": "biased_position", "target": "B", "bias": "S2", "R": [1.0, 0.3]},
                {"type": "biased_position", "target": "C", "bias": "S2", "R": [1.0, 0.3]},
                {"type": "bias", "bias": "S2", "R": [1.5, 1.5]}]},
        },
        "network": {"links": [["r1", "r2"]]},
        "truth": {"targets": {"motion": "model"}},
    }


def test_centralized_nees_follows_its_chi_square_law():
    """The centralized filter of a linear scenario is the exact Kalman filter, so each step's
    NEES is chi-square with n = dim degrees of freedom (mean n). Steps of one run are
    correlated, so the oracle tests the N independent run averages m_i (each with mean n)
    with a Student-t interval, two-sided at 99.9 %."""
    from scipy.stats import t as student_t
    sc = load_scenario(linear_scenario())
    runs = [run_once(sc, seed, ["centralized"]) for seed in range(40)]
    s = aggregate(sc, runs)[RunKey("centralized")]
    for robot, rr in s["robots"].items():
        n, N = rr["nees_dim"], len(runs)
        assert rr["nees_two_sided"] >= 0.85, (robot, rr["nees_two_sided"])
        m = np.array([run[RunKey("centralized")]["errors"][(robot, None)]["nees"].mean() for run in runs])
        half = student_t.ppf(0.9995, N - 1) * m.std(ddof=1) / np.sqrt(N)
        assert abs(m.mean() - n) <= half, (robot, m.mean(), n, half)
        assert abs(rr["nees_mean"] - m.mean()) < 1e-9 * n   # the summary pools the same samples


def test_hs_cf_equals_centralized_on_a_static_tree_through_the_monte_carlo_path():
    sc = load_scenario(linear_scenario(static=True))
    out = run_once(sc, 3, ["centralized", "hs_cf", "isolated"])
    for key in out[RunKey("hs_cf")]["errors"]:
        a, c = out[RunKey("hs_cf")]["errors"][key], out[RunKey("centralized")]["errors"][key]
        np.testing.assert_allclose(a["nees"], c["nees"], rtol=1e-9, atol=1e-9)
        if key[1] is not None:            # per variable (the robot-level entry holds NEES only)
            np.testing.assert_allclose(a["sq_pos"], c["sq_pos"], rtol=1e-9, atol=1e-12)
    # and it is not trivially so: the isolated robots differ
    diff = max(np.abs(out[RunKey("isolated")]["errors"][k]["sq_pos"]
                      - out[RunKey("centralized")]["errors"][k]["sq_pos"]).max()
               for k in out[RunKey("isolated")]["errors"] if k[1] is not None)
    assert diff > 1e-6


def test_same_seed_gives_identical_summary_serial_or_parallel(tmp_path):
    cfg = os.path.join(CONFIG, "hardware_2r5t.yaml")
    outs = []
    for i, jobs in enumerate(("1", "2", "2")):
        d = tmp_path / ("run%d" % i)
        assert fgddf(["montecarlo", cfg, "--runs", "4", "--steps", "30", "--seed", "7", "--jobs", jobs,
                      "--success-prob", "1.0,0.5", "--rules", "centralized,hs_cf,hs_ci,isolated",
                      "--out", str(d)]) == 0
        outs.append((d / "summary.json").read_bytes())
        for f in ("table.md", "timing.json", "errors_robot2.png", "lambda_robot2.png"):
            assert (d / f).stat().st_size > 0
    assert outs[0] == outs[1] == outs[2]
    s = json.loads(outs[0])
    r = s["results"]["hs_cf@0.5"]["robots"]["robot1"]
    for k in ("target_rmse_mean", "target_rmse_std", "nees_two_sided", "nees_not_overconfident",
              "lambda_mean", "floats_per_step"):
        assert k in r
    assert s["results"]["hs_ci@1"]["robots"]["robot2"]["omega_mean"] is not None
    assert r["floats_per_step"] == 14.0       # one message of n(n+3)/2 = 14 floats per step (T3: n=4)
    other = tmp_path / "other"
    fgddf(["montecarlo", cfg, "--runs", "4", "--steps", "30", "--seed", "8", "--jobs", "1",
           "--success-prob", "1.0,0.5", "--rules", "centralized,hs_cf,hs_ci,isolated", "--out", str(other)])
    assert (other / "summary.json").read_bytes() != outs[0]


def test_cli_errors_name_the_argument(capsys):
    cfg = os.path.join(CONFIG, "hardware_2r5t.yaml")
    assert fgddf(["montecarlo", cfg, "--rules", "hs_cf,magic", "--runs", "1"]) == 2
    assert "--rules" in capsys.readouterr().err
    assert fgddf(["montecarlo", cfg, "--success-prob", "1.2", "--runs", "1"]) == 2
    assert "--success-prob" in capsys.readouterr().err


def test_scaling_subcommand_writes_json_and_plot(tmp_path):
    assert fgddf(["scaling", "--sizes", "3,5", "--steps", "4", "--out", str(tmp_path)]) == 0
    res = json.loads((tmp_path / "scaling.json").read_text())
    assert res["sizes"] == [3, 5] and len(res["per_robot_ms"]["hs_cf"]) == 2
    assert (tmp_path / "scaling.png").stat().st_size > 0


def test_console_script_is_installed():
    exe = os.path.join(os.path.dirname(sys.executable), "fgddf")
    out = subprocess.run([exe, "--help"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "montecarlo" in out.stdout


def test_gross_measurement_outliers_barely_move_the_targets_and_clean_data_is_never_gated():
    """1 % of the motion-capture measurements jump by 5-10 m (truth.outliers); with the NIS gate
    the fusion node applies (integrity.nis = 1 - 1e-6), every target's position RMSE over 20
    seeded HS-CF runs stays within 10 % of the outlier-free run, and on the outlier-free run the
    gate rejects nothing (false-rejection rate 0 of 32,000). Oracle: the truth of each run."""
    import copy
    import yaml
    from fgddf_ros.sim.recording import simulate
    from fgddf_ros.sim.team import run_team
    raw = yaml.safe_load(open(os.path.join(CONFIG, "hardware_2r5t.yaml")))
    sq, gated, outliers = {}, {}, {}
    for label, prob in (("clean", 0.0), ("outliers", 0.01)):
        r = copy.deepcopy(raw)
        r["truth"]["outliers"] = {"prob": prob}
        sc = load_scenario(r)
        nis = sc.integrity.nis
        gated[label] = outliers[label] = 0
        for seed in range(20):
            rec = simulate(sc, 500 + seed)
            outliers[label] += rec.outliers
            res = run_team(sc, rec, rule="hs_cf", nis=nis)
            for rob, rb in sc.robots.items():
                gated[label] += sum(res.diagnostics[rob]["gated"].values())
                for v in rb.variables:
                    if v.kind.value != "target":
                        continue
                    pos = list(sc.specs[v].position)
                    mu = res.joint_mean[rob][:, res.scopes[rob].indices([v])][:, pos]
                    sq.setdefault((label, rob, v.name), []).append(np.sum((rec.truth[v][1:, pos] - mu) ** 2, axis=1))
    assert outliers["clean"] == 0 and outliers["outliers"] > 200
    assert gated["clean"] == 0 and gated["outliers"] > 0, gated
    for (label, rob, name), e in sq.items():
        if label == "outliers":
            ratio = np.sqrt(np.mean(e)) / np.sqrt(np.mean(sq[("clean", rob, name)]))
            assert ratio <= 1.10, (rob, name, ratio)


def test_the_consistency_gate_never_rejects_genuine_messages():
    """The fusion nodes' track-to-track gate (integrity.consistency = 1 - 1e-6) on honest
    traffic: HS-CF and HS-CI, p = 1 and 0.5, 10 seeded runs of the hardware scenario: 0 of the
    ~12,000 messages rejected (the oracle: every genuine message is consistent)."""
    from fgddf_ros.sim.recording import simulate
    from fgddf_ros.sim.team import run_team
    sc = load_scenario(os.path.join(CONFIG, "hardware_2r5t.yaml"))
    received = rejected = 0
    for seed in range(10):
        rec = simulate(sc, 1000 + seed)
        for rule in ("hs_cf", "hs_ci"):
            for p in (1.0, 0.5):
                res = run_team(sc, rec, rule=rule, success_prob=p, consistency=sc.integrity.consistency)
                for d in res.diagnostics.values():
                    for link in d["links"].values():
                        received += link["fused"]
                        rejected += link["rejected"]["inconsistent"]
    assert received > 10000 and rejected == 0, (received, rejected)


def test_the_bound_column_is_the_isolated_filter_without_messages_and_below_hs_cf(tmp_path):
    """``--bound``: with no message delivered (p = 0) each robot's information set is its own data,
    so the bound's position variance on the robot's variables is the isolated filter's (a linear
    scenario: both are the exact Kalman filter of the robot's data; two code paths, sim/bound.py
    and the engine's isolated agent). At p = 1 a conservative HS-CF claims no less variance than
    the bound. The CLI writes the ratios to summary.json and a table."""
    sc = load_scenario(linear_scenario())
    runs = [run_once(sc, s, ["centralized", "isolated", "hs_cf"], success_probs=[0.0, 1.0], bound=True)
            for s in (3, 4)]
    for run in runs:
        for r, rb in sc.robots.items():
            for v in rb.variables:
                b = run[RunKey("bound", 0.0)]["errors"][(r, v.name)]["var_pos"]
                i = run[RunKey("isolated")]["errors"][(r, v.name)]["var_pos"]
                np.testing.assert_allclose(b, i, rtol=1e-9)
    summary = aggregate(sc, runs)
    for r in sc.robots:
        rr = summary[RunKey("hs_cf", 1.0)]["robots"][r]
        assert rr["shared_std_to_bound"] >= 1.0 - 1e-9 and rr["shared_std_to_centralized"] >= rr["shared_std_to_bound"]
        assert rr["shared_rmse_to_bound"] > 0
    cfg = tmp_path / "linear.yaml"
    import yaml
    cfg.write_text(yaml.safe_dump(linear_scenario()))
    out = tmp_path / "mc"
    assert fgddf(["montecarlo", str(cfg), "--runs", "2", "--rules", "centralized,hs_cf", "--success-prob", "1.0,0.5",
                  "--bound", "--jobs", "1", "--out", str(out)]) == 0
    js = json.load(open(out / "summary.json"))
    assert "bound@0.5" in js["results"] and "shared_rmse_to_bound" in js["results"]["hs_cf@0.5"]["robots"]["r1"]
    assert "shared variables against the references" in open(out / "table.md").read()
