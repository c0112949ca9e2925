"""``make bench BENCH_ARGS=trust``: the CPU cost of the trust checks (docs/theory.md §12).

Runs each scenario's team offline with the fusion nodes' gates (NIS, consistency), once without
and once with the trust checks (ceiling, window test, quarantine, lock-in monitor), alternating,
``repeats`` times on the same recording, and prints the smallest process CPU time of each and the
difference per fusion message received. A speed figure, never asserted in a test.
"""
import argparse
import os
import time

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
    import numpy as np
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


def main(argv=None):
    here = os.path.join(os.path.dirname(__file__), "..", "..", "config")
    p = argparse.ArgumentParser(prog="make bench BENCH_ARGS=trust", description=__doc__.split("\n")[0])
    p.add_argument("--configs", default="hardware_2r5t,hardware_4r7t", help="scenario names in config/")
    p.add_argument("--steps", type=int, default=400)
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--false-alarms", type=int, default=0, metavar="RUNS",
                   help="instead: the checks on RUNS clean runs of each scenario at p = 1 and 0.5 "
                        "(quarantines, re-initialisations, rejections, RMSE against the same runs without them)")
    a = p.parse_args(argv)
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
