"""The figures of ``make bench --against``, measured inside one source tree.

:mod:`fgddf_ros.programs.bench` runs this file's source (``python -c``) in a subprocess whose
``PYTHONPATH`` and working directory are one revision's tree, so that each revision's figures
come from its own code and two revisions never share an interpreter. It therefore imports no
``fgddf_ros`` module at the top and finds the API where either layout keeps it: the layered
tree of today (``fgddf_ros.sim.team``, ...) or the flat one of older revisions
(``fgddf_ros.run``, ...).

``step``: the median wall time of one robot step of the hardware scenario per rule and of the
centralized filter's step, written as JSON to ``--json``. The Monte Carlo figure needs no probe:
the bench runs the revision's own ``fgddf montecarlo`` (:func:`cli_module` names it).
"""
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import importlib  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402

#: where each piece of the API lives: today's layered tree first, then the flat one
LAYOUTS = {
    "run_team": ("fgddf_ros.sim.team", "fgddf_ros.run"),
    "run_centralized": ("fgddf_ros.sim.team", "fgddf_ros.run"),
    "simulate": ("fgddf_ros.sim.recording", "fgddf_ros.sim"),
    "load_scenario": ("fgddf_ros.scenario.loader", "fgddf_ros.scenario"),
}

#: the ``fgddf`` command's module, by the file that holds it in the tree
CLI_MODULES = (("fgddf_ros/programs/cli.py", "fgddf_ros.programs.cli"), ("fgddf_ros/cli.py", "fgddf_ros.cli"))


def cli_module(tree):
    """The module of ``fgddf`` (run with ``python -m``) in the source tree ``tree``.

    Raises
    ------
    FileNotFoundError
        Neither layout's command line is in ``tree``.
    """
    for path, module in CLI_MODULES:
        if os.path.exists(os.path.join(tree, path)):
            return module
    raise FileNotFoundError("no fgddf command line (%s) in %s" % (" or ".join(p for p, _ in CLI_MODULES), tree))


def api(name):
    """The function ``name`` of :data:`LAYOUTS` from whichever layout this tree has."""
    for module in LAYOUTS[name]:
        try:
            mod = importlib.import_module(module)
        except ImportError:
            continue
        if hasattr(mod, name):
            return getattr(mod, name)
    raise ImportError("%s: in none of %s" % (name, ", ".join(LAYOUTS[name])))


def step_figures(config, runs, steps, rules=("hs_cf", "hs_ci")):
    """Median one-step wall time [ms] per rule and of the centralized step, ``runs`` seeded runs.

    Parameters
    ----------
    config : str
        Scenario YAML.
    runs, steps : int
        Seeds ``0 .. runs-1``, ``steps`` steps each.
    rules : tuple of str
        Fusing rules to time (each revision has at least hs_cf and hs_ci).

    Returns
    -------
    dict
        ``{rule or "centralized": {"median_ms": float, "samples": int}}``.
    """
    import numpy as np
    load_scenario, simulate = api("load_scenario"), api("simulate")
    run_team, run_centralized = api("run_team"), api("run_centralized")
    sc = load_scenario(config)
    recs = [simulate(sc, s, steps=steps) for s in range(runs)]
    run_team(sc, recs[0], rule="hs_cf")  # warm-up (caches, imports)
    times = {}
    for rule in rules:
        times[rule] = np.concatenate([np.concatenate(list(run_team(sc, rec, rule=rule).step_time.values()))
                                      for rec in recs])
    times["centralized"] = np.concatenate([run_centralized(sc, rec).step_time["centralized"] for rec in recs])
    return {k: {"median_ms": float(np.median(t) * 1e3), "samples": int(t.size)} for k, t in times.items()}


def main(argv=None):
    p = argparse.ArgumentParser(prog="fgddf-benchprobe", description=__doc__.split("\n")[0])
    p.add_argument("what", choices=["step"])
    p.add_argument("--config", required=True, help="scenario YAML")
    p.add_argument("--runs", type=int, default=5)
    p.add_argument("--steps", type=int, default=400)
    p.add_argument("--json", required=True, help="write the figures here")
    a = p.parse_args(argv)
    res = step_figures(a.config, a.runs, a.steps)
    with open(a.json, "w") as f:
        json.dump(res, f, indent=1, sort_keys=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
