"""The centralized filter on a bag's recorded measurements: the reference of a team run.

The robots of a recorded run fused what their network delivered; the centralized filter
(:meth:`~fgddf_ros.scenario.loader.Scenario.make_centralized`) is fed, at each step, every
measurement that any robot's node used at that step (the lists in the recorded ``Estimate``
messages). Its marginal on a robot's variables is the most that robot could know, so

* the worst direction (:func:`~fgddf_ros.analysis.metrics.worst_direction`) of a robot's
  recorded covariance against it is at most 1 for a conservative rule, whatever was lost;
* a robot's RMSE divided by the centralized RMSE on the same steps shows what fusion recovered.

The comparison needs a common start: every robot's first recorded step must be the same
(the robots were given one ``start_time``), otherwise a robot that joined later holds a fresh
prior that the centralized filter has already predicted, and :func:`compare_to_centralized`
says so instead of comparing.
"""
import numpy as np

from .measurements import MeasurementIndex
from .metrics import worst_direction
from ..runtime.robot import RobotRuntime


class NoCentralizedReference(ValueError):
    """The bag does not allow the centralized reference (the message says why)."""


class NoCommonStart(NoCentralizedReference):
    """The robots of a bag did not start at the same step (the message lists them)."""


def centralized_on_bag(bag, sc):
    """Run the centralized filter on the bag's measurements.

    Returns
    -------
    (scope, dict)
        The centralized scope and ``{step: (mean, cov)}`` for every step that all robots recorded.
    """
    robots = [r for r in sc.robots if bag.estimates.get(r)]
    firsts = {r: bag.estimates[r][0].step for r in robots}
    if len(set(firsts.values())) > 1:
        raise NoCommonStart("robots started at different steps (%s): no common centralized reference"
                            % ", ".join("%s %d" % kv for kv in sorted(firsts.items())))
    recs = {r: {e.step: e for e in bag.estimates[r]} for r in robots}
    meas = {}
    for r in robots:
        rt = RobotRuntime(sc, r)   # its intake turns message fields into engine measurements
        meas[r] = MeasurementIndex(bag.measurements.get(r, []),
                                   lambda m, rt=rt: rt.measurement(m.sensor, m.variables, m.landmark, m.value, m.cov))
    c = sc.make_centralized()
    first = next(iter(firsts.values())) if firsts else 0
    last = max((bag.estimates[r][-1].step for r in robots), default=first)
    out = {}
    for k in range(first + 1, last + 1):
        c.predict()
        ms = []
        for r in robots:
            for key in (recs[r][k].measurements if k in recs[r] else []):
                m = meas[r].get(key, recs[r][k].stamp)
                if m is None:
                    raise NoCentralizedReference("%s used measurement %s #%d at step %d, which the bag does not "
                                                 "hold (the recorder connected late?)" % (r, key[0], key[1], k))
                ms.append(m)
        if ms:
            c.update(ms)
        if all(k in recs[r] for r in robots):
            out[k] = c.moments()
    return c.scope, out


def compare_to_centralized(bag, sc, truth=None):
    """Per robot: worst direction against the centralized filter and RMSE ratios.

    Returns ``{robot: {"worst_direction_max", "worst_direction_median", "steps",
    "rmse_to_centralized": {variable: ratio}}}``; raises :class:`NoCommonStart` when the
    robots did not start together. ``truth``: a :class:`~fgddf_ros.analysis.truth.Truth` for the
    RMSE ratios (none computed without it).
    """
    scope, cen = centralized_on_bag(bag, sc)
    out = {}
    for r in (r for r in sc.robots if bag.estimates.get(r)):
        wd, sq_r, sq_c = [], {}, {}
        for e in bag.estimates[r]:
            if e.step not in cen:
                continue
            order = [sc.variable(n) for n in e.variables]
            idx = scope.indices(order)
            mu_c, P_c = cen[e.step]
            wd.append(worst_direction(e.cov, P_c[np.ix_(idx, idx)]))
            if truth is None:
                continue
            offs = np.concatenate([[0], np.cumsum(e.dims)])
            for i, v in enumerate(order):
                t = truth.at(sc, v, np.array([e.stamp]))
                if t is None or not np.isfinite(t[0]).all():
                    continue
                pos = list(sc.specs[v].error_components)
                own = e.mean[offs[i]:offs[i + 1]][pos]
                ci = scope.indices([v])
                ref = mu_c[ci][pos]
                sq_r.setdefault(v.name, []).append(np.sum((t[0] - own) ** 2))
                sq_c.setdefault(v.name, []).append(np.sum((t[0] - ref) ** 2))
        out[r] = {"steps": len(wd), "worst_direction_max": float(max(wd)) if wd else None,
                  "worst_direction_median": float(np.median(wd)) if wd else None,
                  "rmse_to_centralized": {n: float(np.sqrt(np.mean(sq_r[n]) / np.mean(sq_c[n])))
                                          for n in sq_r if np.mean(sq_c[n]) > 0}}
    return out
