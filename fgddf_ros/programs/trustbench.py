"""``make bench BENCH_ARGS=trust``: the CPU cost of the trust checks (docs/theory.md §12).

Runs each scenario's team offline with the fusion nodes' gates (NIS, consistency), once without
and once with the trust checks (ceiling, window test, quarantine, lock-in monitor), alternating,
``repeats`` times on the same recording, and prints the smallest process CPU time of each and the
difference per fusion message received. A speed figure, never asserted in a test.

``--false-alarms RUNS``: the checks on clean runs (quarantines, re-initialisations, rejections,
RMSE against the same runs without them). ``--faults SEEDS``: the paired fault and attack runs
of hardware_2r5t (a forger, a biased sensor, a misconfigured teammate; :mod:`fgddf_ros.sim.faults`),
each with and without the checks, against the clean run on the same recording.
"""
import argparse
import os
import time

import numpy as np

from ..scenario.loader import load_scenario
from ..sim.recording import simulate
from ..sim.team import run_team

GATES = dict(rule="hs_cf", nis=0.999999, consistency=0.999999)


def trust_cost(config, steps=400, repeats=7, seed=0):
    """``(messages, cpu_without, cpu_with)``: smallest process CPU seconds of ``repeats`` runs each."""
    sc = load_scenario(config)
    rec = simulate(sc, seed, steps=steps)
    best = {False: float("inf"), True: float("inf")}
    msgs = 0
    for _ in range(repeats):
        for trust in (False, True):
            c0 = time.process_time()
            res = run_team(sc, rec, trust=trust or None, **GATES)
            best[trust] = min(best[trust], time.process_time() - c0)
            msgs = sum(res.messages_sent.values())
    return msgs, best[False], best[True]


def false_alarms(config, runs, success_prob, seed=100):
    """The trust checks on a clean team: ``(quarantines, reinitializations, rejections, rmse_ratio)``
    over ``runs`` seeded runs (seeds ``seed``...) with the nodes' gates, against the same runs without
    the checks (target position RMSE of every robot, with / without)."""
    sc = load_scenario(config)
    q = r = 0
    rejected = {}
    se = {True: 0.0, False: 0.0}
    for s in range(seed, seed + runs):
        rec = simulate(sc, s)
        res = {t: run_team(sc, rec, success_prob=success_prob, trust=t or None, **GATES) for t in (False, True)}
        for robot, d in res[True].diagnostics.items():
            t = d["trust"]
            q += sum(lk["quarantines"] for lk in t["links"].values())
            r += t["reinitializations"]
            for lk in d["links"].values():
                for k, v in lk["rejected"].items():
                    if v:
                        rejected[k] = rejected.get(k, 0) + v
            for v in res[True].means[robot]:
                if v.kind.value != "target":
                    continue
                pos = list(sc.specs[v].position)
                for t in (False, True):
                    se[t] += float(((res[t].means[robot][v][:, pos] - rec.truth[v][1:, pos]) ** 2).sum())
    return q, r, rejected, float(np.sqrt(se[True] / se[False]))


def fault_study(config, seeds, steps=450, window=(100, 200)):
    """The paired fault and attack runs of docs/ros.md "Teammates that go wrong" (hardware_2r5t):
    per seed and case, robot1's and robot2's T3 max error in the fault window, from 5 s after it, and
    the clean run's on the same recording, with the trust checks' counts. Yields text lines."""
    from ..sim.faults import biased_sensor, forger, misconfigured, position_errors
    sc = load_scenario(config)
    T3 = sc.variable("T3")
    k0, k1 = window
    five = int(round(5.0 / sc.dt))
    for seed in seeds:
        rec = simulate(sc, seed, steps=steps)
        clean = run_team(sc, rec, trust=True, **GATES)
        cases = [
            ("forger sigma 0.1 m, 3 m off", rec, forger(sc, "robot1", "robot2", "T3", range(k0, k1), sigma=0.1)),
            ("forger at the ceiling, 3 m off", rec, forger(sc, "robot1", "robot2", "T3", range(k0, k1))),
            ("robot1's T3 sensor +3 m", biased_sensor(rec, "robot1", T3, [3.0, 0.0], range(k0, k1)), None),
            ("robot1's T3 sensor +10 m", biased_sensor(rec, "robot1", T3, [10.0, 0.0], range(k0, k1)), None),
        ]
        for name, data, forge in cases:
            for checks in (True, False):
                res = run_team(sc, data, trust=checks or None, forge=forge, **GATES)
                parts = []
                for r in ("robot2", "robot1"):
                    e, c = position_errors(sc, res, rec, r, "T3"), position_errors(sc, clean, rec, r, "T3")
                    back = next(((k - k1) * sc.dt for k in range(k1, len(e)) if e[k:].max() <= 1.5 * c[k:].max()),
                                None)
                    parts.append("%s %.2f (clean %.2f), from 5 s after %.2f (%.2f), back within 1.5x after %s s"
                                 % (r, e[k0:k1].max(), c[k0:k1].max(), e[k1 + five:].max(), c[k1 + five:].max(),
                                    "never" if back is None else "%.1f" % back))
                t = res.diagnostics["robot2"]["trust"] if checks else None
                counts = "" if t is None else "; robot2: quarantines %d, rejected %s" % (
                    t["links"]["robot1"]["quarantines"],
                    {k: v for k, v in res.diagnostics["robot2"]["links"]["robot1"]["rejected"].items() if v})
                yield "seed %d, %s, %s checks: %s%s" % (seed, name, "with" if checks else "without", "; ".join(parts),
                                                        counts)
        bad = misconfigured(simulate(sc, seed, steps=300), "robot1", 100.0)
        for checks in (True, False):
            res = run_team(sc, bad, trust=checks or None, **GATES)
            ref = run_team(sc, simulate(sc, seed, steps=300), trust=True, **GATES)
            mu, P, tr = res.means["robot2"][T3], res.covs["robot2"][T3], bad.truth[T3][1:]
            nees = np.mean([(mu[k] - tr[k]).dot(np.linalg.solve(P[k], mu[k] - tr[k])) for k in range(20, len(mu))])
            e = position_errors(sc, res, bad, "robot2", "T3")[20:]
            c = position_errors(sc, ref, bad, "robot2", "T3")[20:]
            yield ("seed %d, robot1 believing R / 100, %s checks: robot2 T3 RMSE %.3f (clean %.3f, %.2fx), NEES %.2f "
                   "(dim 4)" % (seed, "with" if checks else "without", np.sqrt(np.mean(e ** 2)),
                                np.sqrt(np.mean(c ** 2)), np.sqrt(np.mean(e ** 2) / np.mean(c ** 2)), nees))


def main(argv=None):
    here = os.path.join(os.path.dirname(__file__), "..", "..", "config")
    p = argparse.ArgumentParser(prog="make bench BENCH_ARGS=trust", description=__doc__.split("\n")[0])
    p.add_argument("--configs", default="hardware_2r5t,hardware_4r7t", help="scenario names in config/")
    p.add_argument("--steps", type=int, default=400)
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--false-alarms", type=int, default=0, metavar="RUNS",
                   help="instead: the checks on RUNS clean runs of each scenario at p = 1 and 0.5 "
                        "(quarantines, re-initialisations, rejections, RMSE against the same runs without them)")
    p.add_argument("--faults", default=None, metavar="SEEDS",
                   help="instead: the paired fault and attack runs of hardware_2r5t for these seeds (e.g. 0,1)")
    a = p.parse_args(argv)
    if a.faults:
        for line in fault_study(os.path.join(here, "hardware_2r5t.yaml"), [int(x) for x in a.faults.split(",")]):
            print(line, flush=True)
        return
    if a.false_alarms:
        for name in a.configs.split(","):
            for prob in (1.0, 0.5):
                q, r, rej, ratio = false_alarms(os.path.join(here, name + ".yaml"), a.false_alarms, prob)
                print("clean %s, p = %.1f, %d runs: %d quarantines, %d re-initialisations, rejections %s, "
                      "target RMSE with / without the checks %.6f" % (name, prob, a.false_alarms, q, r, rej or "none",
                                                                      ratio))
        return
    for name in a.configs.split(","):
        msgs, off, on = trust_cost(os.path.join(here, name + ".yaml"), a.steps, a.repeats)
        print("trust checks, %s (%d steps, %d messages): CPU %.3f s without, %.3f s with (min of %d): "
              "%.1f us per message, +%.1f %% of the run" % (name, a.steps, msgs, off, on, a.repeats,
                                                           (on - off) / msgs * 1e6, 100 * (on - off) / off))


if __name__ == "__main__":
    main()
