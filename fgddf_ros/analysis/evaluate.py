"""Evaluate recorded runs: decode a bag, compare estimates with the motion-capture truth.

Per robot and variable: position RMSE (targets against the motion-capture body of the
target at the estimate's stamp; biases against the scenario's true value), position
NEES with its chi-square bounds over the evaluated steps, 2-sigma envelopes, lambda and
omega over time; per link: messages and bytes, fused, dropped and rejected counts.
Pure Python (``rosbags``): no ROS installation needed.
"""
import json
import os

import numpy as np
from scipy.stats import chi2

from .bagio import BagError, read_bag
from .centralized import NoCentralizedReference, compare_to_centralized
from .latency import fusion_latencies, latency_summary
from ..engine import message_floats
from .metrics import nees, nees_bounds
from .report import fmt, text_table
from ..scenario.loader import load_scenario
from .truth import from_bag_data


def scenario_of(bag):
    """The scenario recorded in the bag (the fusion nodes' latched settings)."""
    for robot in sorted(bag.settings_messages):
        y = bag.settings_messages[robot].get("scenario_yaml")
        if y:
            import yaml
            return load_scenario(yaml.safe_load(y))
    raise BagError("bag %s has no /<robot>/settings message with the scenario" % bag.path)


def evaluate_bag(path, alpha=0.05, truth=None):
    """Summary dict and per-step series of one bag (see the module docstring).

    ``truth``: a :class:`~fgddf_ros.analysis.truth.Truth` (default: the bag's own motion capture).
    """
    bag = read_bag(path)
    sc = scenario_of(bag)
    truth = from_bag_data(bag) if truth is None else truth   # built once for all three uses below
    summary, series = evaluate_estimates(bag, sc, bag.estimates, bag.settings, alpha, truth)
    summary["bag"] = os.path.basename(path)
    summary["links"] = link_counts(bag)
    summary["latency"] = latency_summary(fusion_latencies(bag, sc.dt))
    summary["diagnostics"] = bag.diagnostics
    if bag.local_estimates:   # phase "local": published before fusion; errors and publish delay
        local, _ = evaluate_estimates(bag, sc, bag.local_estimates, bag.settings, alpha, truth)
        summary["local"] = {"robots": local["robots"], "publish_delay": publish_delays(bag)}
    try:
        summary["centralized"] = compare_to_centralized(bag, sc, truth)
    except NoCentralizedReference as e:
        summary["centralized"] = {"unavailable": str(e)}
    return summary, series, sc


def evaluate_estimates(bag, sc, estimates, settings, alpha=0.05, truth=None):
    """Errors of ``estimates`` (``BagData.estimates``-shaped) against ``truth`` (default: the
    bag's motion capture). Targets without truth are listed in ``summary["no_truth"]``."""
    truth = from_bag_data(bag) if truth is None else truth
    summary = {"bag": os.path.basename(bag.path), "scenario": sc.name, "robots": {}, "links": {},
               "truth": truth.source, "no_truth": [], "truth_out_of_time": []}
    series = {}
    for robot, ests in sorted(estimates.items()):
        st = settings.get(robot)   # None: no settings recorded
        stamps = np.array([e.stamp for e in ests])
        names = ests[0].variables
        dims = ests[0].dims
        offs = np.concatenate([[0], np.cumsum(dims)])
        rr = {"rule": ests[0].rule if st is None else st.rule,
              "success_prob": None if st is None else st.success_prob, "steps": len(ests),
              "lambda_mean": float(np.mean([e.deflation for e in ests])), "variables": {}}
        series[robot] = {"stamps": stamps, "lambda": np.array([e.deflation for e in ests]), "variables": {}}
        for i, name in enumerate(names):
            v = sc.variable(name)
            pos = list(sc.specs[v].error_components)
            sl = slice(offs[i], offs[i + 1])
            mu = np.array([e.mean[sl][pos] for e in ests])
            P = np.array([e.cov[sl, sl][np.ix_(pos, pos)] for e in ests])
            tv = truth.at(sc, v, stamps)
            if tv is None:
                if name not in summary["no_truth"]:
                    summary["no_truth"].append(name)
                continue
            ok = np.isfinite(tv).all(axis=1)
            if not ok.any() and name not in summary["truth_out_of_time"]:
                summary["truth_out_of_time"].append(name)
            err = tv - mu
            ne = np.full(len(ests), np.nan)
            ne[ok] = nees(err[ok], P[ok])
            n_ok = int(ok.sum())
            d = {"evaluated_steps": n_ok}
            if n_ok:
                lo, hi = nees_bounds(1, len(pos), alpha)          # one sample
                d.update({"rmse": float(np.sqrt(np.mean(np.sum(err[ok] ** 2, axis=1)))),
                          "rmse_axes": np.sqrt(np.mean(err[ok] ** 2, axis=0)).tolist(),
                          "nees_mean": float(np.mean(ne[ok])), "nees_dim": len(pos),
                          "nees_mean_bounds": [float(x) for x in nees_bounds(n_ok, len(pos), alpha)],
                          "nees_in_interval": float(np.mean((ne[ok] >= lo) & (ne[ok] <= hi))),
                          # errors are correlated in time (a bias barely changes), so the run
                          # average is compared with the single-sample quantile too
                          "nees_single_sample_975": float(chi2.ppf(0.975, len(pos))),
                          "two_sigma_mean": (2 * np.sqrt(np.mean(np.diagonal(P[ok], axis1=1, axis2=2), axis=0))).tolist()})
            rr["variables"][name] = d
            series[robot]["variables"][name] = {"err": err, "sigma": np.sqrt(np.diagonal(P, axis1=1, axis2=2)),
                                                 "ok": ok, "nees": ne}
        om = [w for e in ests for w in e.fused_omegas if np.isfinite(w)]
        rr["omega_mean"] = float(np.mean(om)) if om else None
        series[robot]["omega"] = np.array([np.nanmean(e.fused_omegas) if e.fused_omegas and
                                           np.isfinite(e.fused_omegas).any() else np.nan for e in ests])
        summary["robots"][robot] = rr
    return summary, series


def publish_delays(bag):
    """Per robot: p50/p95/max [s] from a step's time to the recorder's receipt of its first
    published estimate (phase ``local``), the same for the fused one (``/<robot>/estimate``), and
    (``processed``) from a step's time to its processing on the node's clock (the recorder's own
    delay left out; bags that carry ``Estimate.processed``)."""
    out = {}
    for robot, recs in bag.local_estimates.items():
        row = {}
        fused = bag.estimates.get(robot, [])
        for phase, d in (("local", [e.received - e.stamp for e in recs if e.received is not None]),
                         ("fused", [e.received - e.stamp for e in fused if e.received is not None]),
                         ("processed", [e.processed - e.stamp for e in recs if e.processed])):
            d = np.array(d)
            if d.size:
                row[phase] = {"p50": float(np.percentile(d, 50)), "p95": float(np.percentile(d, 95)),
                              "max": float(d.max()), "n": int(d.size)}
        out[robot] = row
    return out


def link_counts(bag):
    """Messages, floats, bytes, fused and not-fused counts (with reasons) per directed link."""
    links = {}
    for (s, r), msgs in bag.fusion.items():
        acks = bag.acks.get((r, s), [])
        reasons = {}
        for a in acks:
            if not a.fused:
                reasons[a.reason] = reasons.get(a.reason, 0) + 1
        floats = sum(message_floats(len(m.zeta)) for m in msgs)
        links["%s->%s" % (s, r)] = {
            "messages": len(msgs), "floats_sent": floats,
            "bytes_payload": 8 * sum(len(m.zeta) + m.Lambda.size for m in msgs),
            "acked": len(acks), "fused": sum(a.fused for a in acks), "not_fused": reasons}
    return links


def print_summary(summary):
    rows = []
    for robot, rr in summary["robots"].items():
        for name, d in rr["variables"].items():
            if not d.get("evaluated_steps"):
                continue
            rows.append([robot, rr["rule"], fmt(rr.get("success_prob"), "%.2f"), name, d["evaluated_steps"],
                         fmt(d["rmse"]), "%.2f/%d" % (d["nees_mean"], d["nees_dim"]),
                         "%.2f-%.2f" % tuple(d["nees_mean_bounds"]), "%.0f %%" % (100 * d["nees_in_interval"]),
                         fmt(rr["lambda_mean"])])
    print(text_table(["robot", "rule", "p", "state", "steps", "RMSE [m]", "NEES", "NEES 95% bounds",
                      "steps in 95%", "mean lambda"], rows))
    print("(position NEES; the bounds of the run average assume independent steps, which correlated "
          "errors - a bias above all - are not: compare with chi2 97.5 %% = %.2f for one sample)"
          % chi2.ppf(0.975, 2))
    if summary.get("no_truth"):
        print("no truth for %s in %s: targets are evaluated only against motion capture; pass "
              "--truth FILE (CSV/JSON time,name,x,y or a bag with <prefix>/<body>/pose topics)"
              % (", ".join(summary["no_truth"]), summary.get("truth", "the bag")))
    if summary.get("truth_out_of_time"):
        print("truth for %s has no sample within 1 ms of any estimate stamp (%s): check that truth and "
              "bag use the same clock" % (", ".join(summary["truth_out_of_time"]), summary.get("truth")))
    loc = summary.get("local")
    if loc:
        print("\nbefore fusion (phase local, /<robot>/estimate_local) vs fused (/<robot>/estimate): position RMSE [m] "
              "and the delay from a step's time to its processing on the node's clock and to the estimate's "
              "receipt by the recorder")
        rows = []
        for robot, rr in loc["robots"].items():
            fused = summary["robots"].get(robot, {}).get("variables", {})
            pd = loc["publish_delay"].get(robot, {})
            delay = " / ".join("%s p95 %.0f ms" % (ph, 1e3 * pd[ph]["p95"]) for ph in ("processed", "local", "fused")
                               if ph in pd)
            for name, d in rr["variables"].items():
                if d.get("evaluated_steps"):
                    rows.append([robot, name, fmt(d["rmse"]), fmt(fused.get(name, {}).get("rmse")), delay])
                    delay = ""
        print(text_table(["robot", "state", "RMSE local", "RMSE fused", "publish delay"], rows))
    cen = summary.get("centralized", {})
    if "unavailable" in cen:
        print("\nno centralized reference: %s" % cen["unavailable"])
    elif cen:
        print("\nagainst the centralized filter on the recorded measurements (worst direction > 1: the robot "
              "claims more than the optimal filter knows)")
        print(text_table(["robot", "steps", "worst direction max", "median", "RMSE / centralized"],
                         [[r, c["steps"], fmt(c["worst_direction_max"], "%.6f"), fmt(c["worst_direction_median"], "%.6f"),
                           ", ".join("%s %.3f" % kv for kv in c["rmse_to_centralized"].items()) or "-"]
                          for r, c in cen.items()]))
    lat = summary.get("latency", {})

    def ms(link, key):
        v = lat.get(link, {}).get(key)
        return "-" if v is None else "%.1f" % (1e3 * v)

    lrows = [[k, v["messages"], v["floats_sent"], v["fused"], sum(v["not_fused"].values()),
              ", ".join("%s %d" % kv for kv in sorted(v["not_fused"].items())) or "-", ms(k, "p50"), ms(k, "p99")]
             for k, v in summary.get("links", {}).items()]
    if lrows:
        print()
        print(text_table(["link", "messages", "floats", "fused", "not fused", "why not", "latency p50 [ms]",
                          "p99 [ms]"], lrows))
        print("(latency: from the sender's scheduled send, t_k + latency, to the recipient's fusion, in true "
              "time with the recorded clock offsets)")


def error_plot(results, path):
    """Paper Fig. 3: east and north error with 2-sigma of each target, one line per bag.

    Returns False, writing nothing, when no target of any bag has a truth (an empty figure)."""
    targets = sorted({n for s, ser, sc in results for r in ser for n in ser[r]["variables"]
                      if sc.variable(n).kind.value == "target"})
    if not targets:
        return False
    from .plots import plt
    fig, axes = plt.subplots(2, max(1, len(targets)), figsize=(3.6 * max(1, len(targets)), 5.2),
                             squeeze=False, sharex=True)
    colors = ["tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange", "tab:brown"]
    for bi, (summary, ser, sc) in enumerate(results):
        c = colors[bi % len(colors)]
        lab = "%s (%s)" % (summary["bag"], ", ".join(sorted({"%s p=%s" % (rr["rule"], rr["success_prob"])
                                                            for rr in summary["robots"].values()})))
        for j, name in enumerate(targets):
            for robot in sorted(ser):   # the first robot that estimates the target
                if name in ser[robot]["variables"]:
                    d = ser[robot]["variables"][name]
                    t = ser[robot]["stamps"] - ser[robot]["stamps"][0]
                    for ax_i in range(2):
                        ax = axes[ax_i][j]
                        ax.plot(t, d["err"][:, ax_i], color=c, lw=1.0, label=lab if j == 0 and ax_i == 0 else None)
                        ax.plot(t, 2 * d["sigma"][:, ax_i], color=c, lw=0.7, ls="--")
                        ax.plot(t, -2 * d["sigma"][:, ax_i], color=c, lw=0.7, ls="--")
                        ax.set_title("%s %s error [m] (%s)" % (name, "east" if ax_i == 0 else "north", robot),
                                     fontsize=9)
                        ax.grid(alpha=0.3)
                    break
    for row in axes:
        for ax in row:
            lines = [l.get_ydata() for l in ax.get_lines() if l.get_linestyle() == "--"]
            if lines:   # zoom past the prior's transient: 1.5 x the typical 2-sigma bound
                lim = 1.5 * max(np.percentile(np.abs(y[len(y) // 10:]), 90) for y in lines)
                ax.set_ylim(-lim, lim)
    for ax in axes[1]:
        ax.set_xlabel("time [s]")
    fig.legend(loc="lower center", fontsize=8, ncol=2, frameon=False)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def lambda_omega_plot(results, path):
    """Lambda and omega over time of every robot in every evaluated run."""
    from .plots import plt
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for summary, ser, _ in results:
        for robot in sorted(ser):
            t = ser[robot]["stamps"] - ser[robot]["stamps"][0]
            lab = "%s %s" % (summary["bag"], robot)
            axes[0].plot(t, ser[robot]["lambda"], lw=1, label=lab)
            if np.isfinite(ser[robot]["omega"]).any():
                axes[1].plot(t, ser[robot]["omega"], ".", ms=2, label=lab)
    axes[0].set_title(r"deflation constant $\lambda$", fontsize=10)
    axes[1].set_title(r"intersection weight $\omega$ of the own estimate (CI, ICI; HS-CF: its fallbacks)",
                      fontsize=10)
    for ax in axes:
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_outputs(results, out_dir):
    """Print tables; write summary.json, errors.png (if a target has a truth), lambda_omega.png
    into ``out_dir``; returns the names of the files written."""
    os.makedirs(out_dir, exist_ok=True)
    for s, _, _ in results:
        print("\n== %s (scenario %s)" % (s["bag"], s["scenario"]))
        print_summary(s)
    with open(os.path.join(out_dir, "summary.json"), "w") as f:
        json.dump([s for s, _, _ in results], f, indent=1, sort_keys=True, default=float)
    written = ["summary.json"]
    if error_plot(results, os.path.join(out_dir, "errors.png")):
        written.append("errors.png")
    else:
        print("\nerrors.png not written: no target has a truth in these bags (no motion-capture topics "
              "recorded; give --truth FILE)")
    lambda_omega_plot(results, os.path.join(out_dir, "lambda_omega.png"))
    return written + ["lambda_omega.png"]


def evaluate(paths, out_dir, truth=None):
    """Evaluate bags, print tables, write ``summary.json`` and plots into ``out_dir``.

    Returns ``(results, files written)``."""
    results = [evaluate_bag(p, truth=truth) for p in paths]
    return results, write_outputs(results, out_dir)
