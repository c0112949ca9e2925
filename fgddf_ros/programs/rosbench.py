"""``make bench`` part ``ros``: a chain of N robots over a real ROS master, on one machine.

The scenario is :func:`chain_scenario` (the hardware models of ``config/hardware_4r7t.yaml``
on a chain of N robots: a private target per robot, a target shared by each link, a bias per
robot). :func:`fgddf_ros.programs.experiment.run` launches the motion-capture simulator and
every robot's two nodes, the recorder records the estimates, settings, acks and diagnostics,
and the figures are taken from the bag and from ``/proc``:

* late steps: steps a robot processed without a fusion phase (it caught up after running
  late) and neighbours' messages not fused because they came ``late`` or ``stale``, each over
  the steps of the run;
* CPU per fusion node: user + system time over the run's wall time (``/proc/PID/stat``);
* fusion latency p50/p99/max: :func:`fgddf_ros.analysis.latency.fusion_latencies`;
* step time to the first published estimate (phase ``local``, before fusion) and to the fused one:
  the recorder's receipt time less the step's time.
"""
import os
import time

import numpy as np
import yaml

from ..analysis.bagio import read_bag
from ..analysis.latency import fusion_latencies, latency_summary
from ..analysis.report import text_table


def chain_scenario(n, steps=600):
    """The raw scenario dict of ``n`` robots on a chain (targets ``T1..T(2n-1)``, biases ``S1..Sn``)."""
    variables, robots, bodies = {}, {}, {}
    for t in range(1, 2 * n):
        variables["T%d" % t] = {"kind": "target", "dynamics": "target_ncv", "prior": {"mean": 0.0, "cov": 100.0}}
        bodies["T%d" % t] = "target%d" % t
    noise = ([1.0, 10.0], [3.0, 3.0], [10.0, 1.0], [2.0, 2.0])
    for i in range(1, n + 1):
        variables["S%d" % i] = {"kind": "bias", "dynamics": "bias", "prior": {"mean": [5.0, 5.0], "cov": 10.0},
                                "truth": [3.0 + 0.5 * (i % 4), 4.0 - 0.25 * (i % 3)]}
        own = ["T%d" % (2 * i - 2)] if i > 1 else []
        own += ["T%d" % (2 * i - 1)] + (["T%d" % (2 * i)] if i < n else [])
        R = noise[(i - 1) % len(noise)]
        robots["robot%d" % i] = {
            "variables": own + ["S%d" % i], "vicon_body": "jackal%d" % i,
            "sensors": [{"type": "biased_position", "target": t, "bias": "S%d" % i, "R": R} for t in own]
            + [{"type": "bias", "bias": "S%d" % i, "R": R}]}
    return {
        "scenario": {"name": "hardware_chain%d" % n, "dt": 0.1, "steps": steps,
                     "description": "%d robots on a chain, hardware models (make bench ros)" % n},
        "models": {"target_ncv": {"type": "constant_velocity", "Q": 0.08}, "bias": {"type": "static", "dim": 2}},
        "variables": variables, "robots": robots,
        "network": {"links": [["robot%d" % i, "robot%d" % (i + 1)] for i in range(1, n)], "success_prob": 1.0},
        "fusion": {"rule": "hs_cf", "conservative": "conditional", "ci_criterion": "logdet"},
        "filter": {"max_iterations": 1, "tolerance": 0.001},
        "truth": {"targets": {"motion": "straight_then_turn", "speed": 0.5, "straight_time": 4.0, "turn_time": 0.5,
                              "turn_angle_mean_deg": 90.0, "turn_angle_std_deg": 25.0, "area": 10.0}},
        "vicon": {"topic_prefix": "/vrpn_client_node", "frame_id": "world", "bodies": bodies},
    }


def _cpu_seconds(pid):
    with open("/proc/%d/stat" % pid) as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / float(os.sysconf("SC_CLK_TCK"))


def _fusion_pids(out):
    """PIDs of the fusion nodes whose ROS log is under ``out`` (this experiment's processes)."""
    pids = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open("/proc/%s/cmdline" % d, "rb") as f:
                cmd = f.read().split(b"\0")
        except OSError:
            continue
        text = [c.decode(errors="replace") for c in cmd]
        if any(c.endswith("fusion_node") for c in text) and any(out in c for c in text):
            try:   # roslaunch passes the node's namespace in its environment
                with open("/proc/%s/environ" % d, "rb") as f:
                    env = dict(kv.split(b"=", 1) for kv in f.read().split(b"\0") if b"=" in kv)
            except OSError:
                continue
            pids[int(d)] = env.get(b"ROS_NAMESPACE", d.encode()).decode().strip("/")
    return pids


class CpuSampler:
    """``on_tick`` hook of :func:`~fgddf_ros.programs.experiment.run`: CPU time of every fusion node
    between the first tick after the start time and the last before the end."""

    def __init__(self):
        self.first, self.last, self.t_first, self.t_last = {}, {}, None, None

    def __call__(self, out, start, end):
        now = time.time()
        if now < start + 2.0 or now > end - 1.0:   # steady state only
            return
        sample = {}
        for pid, robot in _fusion_pids(out).items():
            try:
                sample[robot] = _cpu_seconds(pid)
            except OSError:
                pass
        if self.t_first is None:
            self.first, self.t_first = sample, now
        self.last, self.t_last = sample, now

    def percent(self):
        if self.t_first is None or self.t_last <= self.t_first:
            return {}
        wall = self.t_last - self.t_first
        return {r: 100.0 * (self.last[r] - self.first[r]) / wall for r in self.last if r in self.first}


def ros_chain_bench(n, duration, out):
    """Run the chain; returns the figures (dict) and prints a table."""
    from . import experiment
    os.makedirs(out, exist_ok=True)
    raw = chain_scenario(n, steps=int(duration * 10) + 50)
    config = os.path.join(out, "hardware_chain%d.yaml" % n)
    with open(config, "w") as f:
        f.write("# generated by fgddf_ros.programs.rosbench.chain_scenario(%d)\n" % n)
        yaml.safe_dump(raw, f, sort_keys=False)
    robots = list(raw["robots"])
    topics = ["/%s/%s" % (r, t) for r in robots for t in ("estimate", "estimate_local", "settings")]
    for a, b in raw["network"]["links"]:
        topics += ["/%s/fusion/ack_to_%s" % (a, b), "/%s/fusion/ack_to_%s" % (b, a)]
    topics.append("/diagnostics")
    cpu = CpuSampler()
    bag = experiment.run(config, out, duration=duration, topics=topics, on_tick=cpu)
    data = read_bag(bag)
    dt = raw["scenario"]["dt"]
    steps = {r: sorted({e.step for e in data.estimates.get(r, [])}) for r in robots}
    total = sum(len(s) for s in steps.values())
    skipped = sum(int(d.get("steps_without_fusion", 0)) for d in data.diagnostics.values())
    catchups = sum(int(d.get("catchups", 0)) for d in data.diagnostics.values())
    early = sum(int(d.get("early_steps", 0)) for d in data.diagnostics.values())
    not_fused = {}
    msgs = 0
    for acks in data.acks.values():
        msgs += len(acks)
        for a in acks:
            if not a.fused:
                not_fused[a.reason] = not_fused.get(a.reason, 0) + 1
    lat = latency_summary(fusion_latencies(data, dt))["all"]
    first = np.array([e.received - e.stamp for rs in data.local_estimates.values() for e in rs if e.received])
    fused_d = np.array([e.received - e.stamp for rs in data.estimates.values() for e in rs if e.received])
    pct = cpu.percent()
    res = {"robots": n, "duration_s": duration, "robot_steps": total, "steps_without_fusion": skipped,
           "catchups": catchups, "early_steps": early, "late_step_percent": 100.0 * skipped / max(1, total),
           "messages_acked": msgs, "not_fused": not_fused,
           "late_message_percent": 100.0 * (not_fused.get("late", 0) + not_fused.get("stale", 0)) / max(1, msgs),
           "latency_ms": {k: (v * 1e3 if k != "n" and v is not None else v) for k, v in lat.items()},
           "first_estimate_delay_ms": {"p50": float(np.percentile(first, 50)) * 1e3 if first.size else None,
                                       "p95": float(np.percentile(first, 95)) * 1e3 if first.size else None},
           "fused_estimate_delay_ms": {"p50": float(np.percentile(fused_d, 50)) * 1e3 if fused_d.size else None,
                                       "p95": float(np.percentile(fused_d, 95)) * 1e3 if fused_d.size else None},
           "cpu_percent_per_fusion_node": pct,
           "cpu_percent_median": float(np.median(list(pct.values()))) if pct else None}
    print("\n== ROS chain: %d robots, 10 Hz, %.0f s, one machine (%d cores)" % (n, duration, os.cpu_count()))
    rows = [["robot steps recorded", total], ["steps without a fusion phase (late)", "%d (%.3f %%)" % (
        skipped, res["late_step_percent"])], ["catch-ups", catchups],
        ["steps processed as soon as their inputs were in", "%d (%.1f %%)" % (early, 100.0 * early / max(1, total))],
        ["messages not fused: late + stale", "%d of %d (%.3f %%)" % (
            not_fused.get("late", 0) + not_fused.get("stale", 0), msgs, res["late_message_percent"])],
        ["fusion latency p50 / p99 / max [ms]", "%.1f / %.1f / %.1f" % (
            res["latency_ms"]["p50"] or 0, res["latency_ms"]["p99"] or 0, res["latency_ms"]["max"] or 0)],
        ["step time -> first estimate (before fusion) p50 / p95 [ms]", "%.1f / %.1f" % (
            res["first_estimate_delay_ms"]["p50"] or 0, res["first_estimate_delay_ms"]["p95"] or 0)],
        ["step time -> fused estimate p50 / p95 [ms]", "%.1f / %.1f" % (
            res["fused_estimate_delay_ms"]["p50"] or 0, res["fused_estimate_delay_ms"]["p95"] or 0)],
        ["CPU per fusion node, median (min-max) [%]", "%.1f (%.1f-%.1f)" % (
            res["cpu_percent_median"] or 0, min(pct.values() or [0]), max(pct.values() or [0]))]]
    print(text_table(["figure", "value"], rows))
    print("(goals: late steps <= 0.1 %%, first estimate p95 <= 0.5 dt = %.0f ms; delays: step time to the "
          "recorder's receipt; bag %s)" % (0.5 * dt * 1e3, bag))
    return res


def nonlinear_bench(config, rules, out, seeds=(0, 1, 2), mc_runs=20, duration=None):
    """The paper's nonlinear study over ROS (``make bench`` part ``nonlinear``): the team of ``config``
    (default sim_5r6t: bicycle robots localising by range and bearing, odometry as control) runs for
    the scenario's length, once per rule and seed, through :func:`~fgddf_ros.programs.experiment.run`.
    The figures:

    * each robot's target RMSE against the centralized filter on the recorded measurements and
      controls (:func:`~fgddf_ros.analysis.centralized.compare_to_centralized`), squared errors pooled
      over its targets, steps and the ROS runs; beside it, the offline Monte Carlo's figure for the
      same rule, over ``mc_runs`` seeds and over the ROS runs' seeds alone (a ROS run's truth is the
      Monte Carlo's run of its seed; its measurement noise is the Vicon nodes' own, another draw);
    * the replay of every robot (:func:`~fgddf_ros.analysis.replay.check_replay`, largest scaled
      difference over the runs);
    * CPU per fusion node (:class:`CpuSampler`, median over the runs).
    """
    from . import experiment
    from ..analysis.centralized import compare_to_centralized
    from ..analysis.replay import check_replay
    from ..analysis.truth import from_bag_data
    from ..analysis.runkey import RunKey
    from ..scenario.loader import load_scenario
    from ..sim.montecarlo import CENTRAL, aggregate, run_once
    sc = load_scenario(config)
    seeds = list(seeds)
    duration = sc.steps * sc.dt if duration is None else duration
    res = {"scenario": sc.name, "duration_s": duration, "seeds": seeds, "mc_runs": mc_runs, "rules": {}}
    mc = {s: run_once(sc, s, [CENTRAL] + list(rules)) for s in sorted(set(range(mc_runs)) | set(seeds))}
    study, same = aggregate(sc, [mc[s] for s in range(mc_runs)]), aggregate(sc, [mc[s] for s in seeds])
    rows = []
    for rule in rules:
        sq = {r: [0.0, 0.0] for r in sc.robots}
        cpu, replay, wd = {r: [] for r in sc.robots}, {r: 0.0 for r in sc.robots}, {r: 0.0 for r in sc.robots}
        for seed in seeds:
            sampler = CpuSampler()
            bag = experiment.run(config, os.path.join(out, "%s_seed%d" % (rule, seed)), rule=rule, duration=duration,
                                 seed=seed, on_tick=sampler)
            data = read_bag(bag)
            cmp = compare_to_centralized(data, sc, truth=from_bag_data(data))
            checks = check_replay(data, sc)
            pct = sampler.percent()
            for r in sc.robots:
                own, base = cmp.get(r, {}).get("target_squared_errors", (0.0, 0.0))
                sq[r][0] += own
                sq[r][1] += base
                replay[r] = max(replay[r], checks[r].scaled if r in checks else float("inf"))
                wd[r] = max(wd[r], cmp.get(r, {}).get("worst_direction_max") or 0.0)
                if r in pct:
                    cpu[r].append(pct[r])
        rr = {}
        for robot in sc.robots:
            ros = float(np.sqrt(sq[robot][0] / sq[robot][1])) if sq[robot][1] > 0 else None
            mcr = study[RunKey(rule)]["robots"][robot].get("target_rmse_to_centralized")
            mc1 = same[RunKey(rule)]["robots"][robot].get("target_rmse_to_centralized")
            c = float(np.median(cpu[robot])) if cpu[robot] else None
            rr[robot] = {"ros": ros, "montecarlo": mcr, "montecarlo_same_seeds": mc1, "cpu_percent": c,
                         "replay_scaled": replay[robot], "worst_direction_max": wd[robot]}
            rows.append([rule, robot, "%.3f" % ros if ros else "-", "%.3f" % mcr if mcr else "-",
                         "%+.1f %%" % (100.0 * (ros / mcr - 1.0)) if ros and mcr else "-",
                         "%.3f (%+.1f %%)" % (mc1, 100.0 * (ros / mc1 - 1.0)) if ros and mc1 else "-",
                         "%.4f" % wd[robot], "%.2g" % replay[robot], "%.1f" % c if c is not None else "-"])
        res["rules"][rule] = rr
    print("\n== the nonlinear study over ROS: %s, %d runs of %.0f s at %g Hz per rule (seeds %s), one machine "
          "(%d cores); Monte Carlo %d runs" % (sc.name, len(seeds), duration, 1.0 / sc.dt,
                                              ",".join(map(str, seeds)), os.cpu_count(), mc_runs))
    print(text_table(["rule", "robot", "target RMSE / centralized (ROS)", "(Monte Carlo)", "ROS vs MC",
                      "MC, the ROS seeds (ROS vs it)", "worst direction", "replay (scaled)", "CPU [%]"], rows))
    print("(goals: ROS within 3 % of the Monte Carlo's ratio; replay <= 1e-9; CPU <= 5 % of a core per node. The "
          "ROS runs' truth is the Monte Carlo's runs of their seeds, their measurement noise the Vicon nodes' "
          "own; squared errors pooled over targets, steps after the prior and runs; worst direction: against "
          "the centralized filter on the recorded inputs, max over runs; CPU: median over runs)")
    return res
