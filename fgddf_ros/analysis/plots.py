"""Figures of a Monte Carlo study (PNG, matplotlib with the Agg backend; no display needed)."""
import textwrap

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

COLORS = {"centralized": "k", "isolated": "0.55", "hs_cf": "tab:blue", "hs_ci": "tab:red",
          "naive": "tab:orange", "hs_ici": "tab:green", "bound": "tab:purple"}


def _label(key):
    return key.label


def _style(key):
    """Colour by rule, solid at full delivery and dotted below (``key``: a RunKey)."""
    p = key.success_prob
    return COLORS.get(key.rule, None), ("-" if p is None or p >= 0.999 else ":")


def error_figure(sc, runs, robot, keys, path, dt):
    """RMSE (solid/dotted) and 2-sigma bound (thin) over time of a robot's pose, heading
    and targets, one panel each, for every (rule, success probability): paper Fig. 2."""
    rb = sc.robots[robot]
    panels = []
    for v in rb.variables:
        if v.kind.value == "pose":
            panels += [(v.name, "sq_pos", "var_pos", "%s position error [m]" % v.name),
                       (v.name, "sq_angle", "var_angle", "%s heading error [rad]" % v.name)]
        else:
            panels.append((v.name, "sq_pos", "var_pos", "%s position error [m]" % v.name))
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.6), squeeze=False)
    for ax, (vname, sq, var, title) in zip(axes[0], panels):
        for key in keys:
            errs = [run[key]["errors"][(robot, vname)] for run in runs]
            rm = np.sqrt(np.mean([e[sq] for e in errs], axis=0))
            sig = 2 * np.sqrt(np.mean([e[var] for e in errs], axis=0))
            t = dt * np.arange(1, len(rm) + 1)
            c, ls = _style(key)
            ax.plot(t, rm, color=c, ls=ls, lw=1.6, label=_label(key) + " RMSE")
            ax.plot(t, sig, color=c, ls=ls, lw=0.8, alpha=0.7, label=_label(key) + r" 2$\sigma$")
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("time [s]")
        ax.set_yscale("log")
        ax.grid(alpha=0.3)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 6), fontsize=8, frameon=False)
    fig.suptitle("%s, %s: RMSE (thick) and 2-sigma (thin) over %d runs" % (sc.name, robot, len(runs)),
                 fontsize=11)
    fig.tight_layout(rect=(0, 0.12 + 0.04 * (len(labels) // 7), 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def lambda_figure(sc, summary, robot, keys, path, dt):
    """Deflation constant lambda over time (mean over runs) for the robot and each key."""
    fig, ax = plt.subplots(figsize=(6, 3.6))
    for key in keys:
        rr = summary[key]["robots"][robot]
        if "lambda_series" not in rr:
            continue
        lam = rr["lambda_series"]
        c, ls = _style(key)
        ax.plot(dt * np.arange(1, len(lam) + 1), lam, color=c, ls=ls, label=_label(key))
    ax.set_xlabel("time [s]")
    ax.set_ylabel(r"deflation constant $\lambda$")
    ax.set_title("%s, %s" % (sc.name, robot), fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def line_figure(xs, series, xlabel, ylabel, title, path, logy=False):
    """A simple multi-line figure: ``series`` maps a label to y values over ``xs``."""
    fig, ax = plt.subplots(figsize=(6, 3.8))
    for lab, ys in series.items():
        ax.plot(xs, ys, marker="o", label=lab)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if logy:
        ax.set_yscale("log")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def losssweep_figure(summary, rules, probs, acks, path, title):
    """Worst direction (left) and shared-variable RMSE / centralized (right) against the success
    probability, one line per rule and ack-loss level, worst robot of each point. With the
    information-set bound in ``summary`` (``fgddf losssweep --bound``): the worst direction against
    it (dotted) and the bound's own RMSE / centralized (black dotted: the best any rule can do)."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    bound = "worst_direction_bound_max" in next(iter(summary[(rules[0], probs[0], acks[0])].values()))
    for rule in rules:
        for ack in acks:
            pts = [summary[(rule, p, ack)] for p in probs]
            wd = [max(r["worst_direction_max"] for r in s.values()) for s in pts]
            rm = [max(r.get("rmse_shared_to_centralized", float("nan")) for r in s.values()) for s in pts]
            lab = rule if not ack else "%s, %.0f %% acks lost" % (rule, 100 * ack)
            ls, mk = ("-", "o") if not ack else ("--", "s")
            axes[0].plot(probs, wd, ls, marker=mk, color=COLORS.get(rule), label=lab)
            axes[1].plot(probs, rm, ls, marker=mk, color=COLORS.get(rule), label=lab)
            if bound:
                wb = [max(r["worst_direction_bound_max"] for r in s.values()) for s in pts]
                axes[0].plot(probs, wb, ":", marker="x", color=COLORS.get(rule), label=lab + " / bound")
    if bound:   # the bound depends on the drop pattern only, not on the rule
        bc = [max(r.get("rmse_shared_bound_to_centralized", float("nan"))
                  for r in summary[(rules[0], p, acks[0])].values()) for p in probs]
        axes[1].plot(probs, bc, ":", marker="x", color="k", label="information-set bound")
    axes[0].axhline(1.0, color="k", lw=0.8)
    axes[0].set_ylabel("worst direction (max over runs, robots, steps)")
    axes[1].set_ylabel("shared-variable RMSE / centralized (worst robot)")
    for ax in axes:
        ax.set_xlabel("message success probability p")
        ax.grid(alpha=0.3)
        ax.ticklabel_format(axis="y", useOffset=False)   # values near 1: no "1e-12 + 1" offset label
    axes[0].legend(fontsize=7)
    if axes[1].get_legend_handles_labels()[0]:
        axes[1].legend(fontsize=7)
    fig.suptitle("\n".join(textwrap.wrap(title, 140)), fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
