"""Property-based fuzz of the runtime and the engine behind it (seeded numpy, no ROS).

10^5 malformed, forged or implausible inputs - fusion messages, acks, measurements - go
through a robot's RobotRuntime between regular steps. Properties:

* nothing raises but the typed errors the API documents (here: none reach the caller);
* a rejected input changes nothing: the filter's version (bumped by every change of the
  estimate) is the same before and after, and every input is counted under exactly one
  reason (the counters grow by one per input);
* the estimate stays finite and within the physical bounds;
* memory grows by at most 5 MB (tracemalloc) over the 10^5 inputs.
"""
import os
import tracemalloc

import numpy as np

from fgddf_ros.engine import FusionMessage
from fgddf_ros.runtime.records import Ack, MeasurementRecord
from fgddf_ros.runtime.robot import RobotRuntime
from fgddf_ros.scenario import load_scenario

from conftest import CONFIG

HW = os.path.join(CONFIG, "hardware_2r5t.yaml")
T0 = 1.8e9
N_INPUTS = 100000


def _weird_numbers(rng, n):
    pool = np.array([np.nan, np.inf, -np.inf, 1e300, -1e300, 1e-320, 0.0, -1.0, 1e13, 3.0])
    return np.where(rng.random(n) < 0.5, pool[rng.integers(0, len(pool), n)], rng.normal(0, 5, n))


def fuzz_fusion(rng, rt, T3, now):
    """A fusion message that is wrong in one or several ways (sometimes in none)."""
    step = rt.agent.step
    kind = rng.integers(0, 12)
    sender = ["robot2", "robot2", "robot9", "robot1", ""][rng.integers(0, 5)]
    recipient = "robot1" if rng.random() < 0.8 else "robot2"
    rule = "hs_cf" if rng.random() < 0.9 else "hs_ci"
    variables, n = [T3], 4
    if kind == 0:
        variables, n = [], 0
    zeta = rng.normal(0, 1, n)
    Lam = np.eye(n) * rng.uniform(0.1, 10)
    if kind == 1:
        zeta = _weird_numbers(rng, n)
    elif kind == 2:
        Lam = Lam.copy()
        Lam[0, 1] += rng.uniform(0.1, 1)                  # asymmetric
    elif kind == 3:
        Lam = Lam * 1e300                                  # implausible information
    elif kind == 4:
        zeta = rng.normal(0, 1, n + 1)                     # wrong size
    elif kind == 5:
        Lam = -Lam                                         # negative definite
    elif kind == 6:
        Lam = np.full((n, n), np.nan)
    elif kind == 7:
        zeta = Lam @ np.full(n, 1e9)                       # a mean 1e9 m away
    steps = [step, step + 1, step - 1, step + 3, 2 ** 32 - 1, -5, step + 6]
    s = steps[rng.integers(0, len(steps))]
    return FusionMessage(sender, recipient, s, rule, variables, zeta, Lam, seq=int(rng.integers(0, 2 ** 31)),
                         stamp=now - rng.uniform(-1, 1))


def fuzz_measurement(rng, rt, now):
    sensors = [("biased_position", ["T3", "S1"], 2), ("bias", ["S1"], 2), ("biased_position", ["T9", "S1"], 2),
               ("range_bearing_target", ["T3"], 2), ("bias", ["S1"], 3)]
    sensor, names, d = sensors[rng.integers(0, len(sensors))]
    value = _weird_numbers(rng, d) if rng.random() < 0.5 else rng.normal(0, 5, d)
    R = np.diag(rng.uniform(0.1, 10, d))
    r = rng.random()
    if r < 0.15:
        R = np.eye(d) * 1e-320
    elif r < 0.3:
        R = R * np.nan
    elif r < 0.4:
        R = -R
    elif r < 0.5:
        R = np.diag(rng.uniform(0.1, 10, d))   # a new valid R each time: the model cache must stay bounded
    stamps = [now + rng.uniform(-0.2, 0.1), now + 1e6, np.nan, now - 100.0]
    stamp = stamps[rng.integers(0, len(stamps))] if rng.random() < 0.5 else now + rng.uniform(-0.05, 0.05)
    return stamp, sensor, names, value, R.ravel()


def total_counts(rt):
    """Inputs counted so far: measurement outcomes, unknown senders, fusion messages received
    and ack outcomes (each input adds exactly one)."""
    d = rt.diagnostics()
    n = sum(v for k, v in d["measurements"].items() if k != "missing") + d["unknown_sender"]   # missing: a gap
    for l in d["links_runtime"].values():
        n += l["received"] + l["late_ack"] + l["acked_fused"] + l["acked_not_fused"] + l["ack_unauthenticated"]
    return n


def test_ten_to_the_five_bad_inputs_change_nothing_and_are_each_counted_once():
    sc = load_scenario(HW)
    rng = np.random.default_rng(20261216)
    rt = RobotRuntime(sc, "robot1", start_time=T0, seed=3)
    T3 = sc.variable("T3")
    g = sc.integrity
    k = 0
    now = T0 + rt.latency
    rt.tick(now)
    tracemalloc.start()
    base = None
    kinds = {"fusion": 0, "ack": 0, "measurement": 0}
    for i in range(N_INPUTS):
        if i % 500 == 0:                          # a regular step every 500 inputs
            k += 1
            now = rt.step_time(k) + rt.latency
            rt.tick(now)
            rt.take_finished()
            if base is None and i >= 5000:
                base = tracemalloc.get_traced_memory()[0]
        version = rt.agent.filter.version
        before = total_counts(rt)
        r = rng.random()
        if r < 0.45:
            kinds["fusion"] += 1
            ack = rt.on_fusion_message(fuzz_fusion(rng, rt, T3, now), now + rng.uniform(0, 0.05),
                                       authenticated=rng.random() < 0.9)
            fused = ack is not None and ack.fused
        elif r < 0.6:
            kinds["ack"] += 1
            a = Ack(["robot2", "robot9"][rng.integers(0, 2)], ["robot1", "x"][rng.integers(0, 2)],
                    int(rng.integers(-2, 2 ** 32 - 1)), int(rng.integers(0, 5)), bool(rng.random() < 0.5))
            rt.on_ack(a, now, authenticated=rng.random() < 0.9)
            fused = False
        else:
            kinds["measurement"] += 1
            stamp, sensor, names, value, R = fuzz_measurement(rng, rt, now)
            rt.on_measurement(MeasurementRecord(robot="robot1", stamp=stamp, source="fuzz", seq=i, sensor=sensor,
                                                variables=names, landmark=-1, value=value, cov=R), now=now)
            fused = False
        assert total_counts(rt) == before + 1, i                      # counted once, under one reason
        if not fused:
            assert rt.agent.filter.version == version, i               # rejected: nothing changed
        mu, cov = rt.agent.moments(copy=False)
        assert np.isfinite(mu).all() and np.abs(mu).max() <= g.mean_max and np.isfinite(cov).all(), i
    grown = tracemalloc.get_traced_memory()[0] - base
    snap = tracemalloc.take_snapshot()
    tracemalloc.stop()
    top = snap.statistics("lineno")[:5]
    assert grown <= 5e6, (grown, [str(t) for t in top])
    assert min(kinds.values()) > 10000, kinds
    assert len(rt.intake.custom) <= 64 and len(rt.intake.pending) <= g.max_pending
    assert all(len(b) <= rt.protocol.max_buffer for b in rt.protocol.future.values())
    d = rt.diagnostics()
    reasons = d["links_runtime"]["robot2"]["rejected_reasons"]
    for r in ("unauthenticated", "non_finite", "not_symmetric", "out_of_bounds", "wrong_dims", "step_window",
              "wrong_rule"):
        assert reasons.get(r, 0) > 0, (r, reasons)
    for r in ("rejected:non_finite", "rejected:out_of_bounds", "rejected:future_stamp", "rejected:unknown_sensor",
              "rejected:not_positive_definite", "rejected:wrong_dims", "stale"):
        assert d["measurements"].get(r, 0) > 0, (r, d["measurements"])
    print("fuzz: %d inputs %s, memory growth %.2f MB; link reasons %s; measurements %s; top %s"
          % (N_INPUTS, kinds, grown / 1e6, reasons, d["measurements"], [str(t) for t in top[:3]]))
