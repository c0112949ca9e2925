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


def main(argv=None):
    here = os.path.join(os.path.dirname(__file__), "..", "..", "config")
    p = argparse.ArgumentParser(prog="make bench BENCH_ARGS=trust", description=__doc__.split("\n")[0])
    p.add_argument("--configs", default="hardware_2r5t,hardware_4r7t", help="scenario names in config/")
    p.add_argument("--steps", type=int, default=400)
    p.add_argument("--repeats", type=int, default=7)
    a = p.parse_args(argv)
    for name in a.configs.split(","):
        msgs, off, on = trust_cost(os.path.join(here, name + ".yaml"), a.steps, a.repeats)
        print("trust checks, %s (%d steps, %d messages): CPU %.3f s without, %.3f s with (min of %d): "
              "%.1f us per message, +%.1f %% of the run" % (name, a.steps, msgs, off, on, a.repeats,
                                                           (on - off) / msgs * 1e6, 100 * (on - off) / off))


if __name__ == "__main__":
    main()
