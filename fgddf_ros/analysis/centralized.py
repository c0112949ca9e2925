"""The centralized filter on a bag's recorded measurements: the reference of a team run.

The robots of a recorded run fused what their network delivered; the centralized filter
(:meth:`~fgddf_ros.scenario.loader.Scenario.make_centralized`) is fed, at each step, every
measurement that any robot's node used at that step (the lists in the recorded ``Estimate``
messages). Its marginal on a robot's variables is the most that robot could know, so

* the worst direction (:func:`~fgddf_ros.analysis.metrics.worst_direction`) of a robot's
  recorded covariance against it is at most 1 for a conservative rule, whatever was lost;
* a robot's RMSE divided by the centralized RMSE on the same steps shows what fusion recovered.

Robots need not start together: a robot that joins later (or restarts) brings its prior into
the team at the step it started, and the centralized filter takes it as an independent
observation (:func:`centralized_on_bag`).
"""
import numpy as np

from .measurements import MeasurementIndex
from ..engine import Measurement
from ..engine.models import LinearMeasurement
from .metrics import worst_direction
from ..runtime.clock import StepClock
from ..runtime.controls import ControlIntake, recorded_controls
from ..runtime.records import EstimateRecord
from ..runtime.robot import RobotRuntime


class NoCentralizedReference(ValueError):
    """The bag does not allow the centralized reference (the message says why)."""


def centralized_on_bag(bag, sc):
    """Run the centralized filter on the bag's measurements.

    The filter knows everything the team knew:

    * the prior of every variable at the first step any robot started from, and, for a robot
      that started later (joined a running team, or restarted: a new run of its node), the prior
      of its variables at the step that run started, as an independent observation
      :math:`(H = I, R = P_0)` of them (that robot brings it into the team);
    * at each step, every measurement a robot's node used at that step (the lists in the recorded
      ``Estimate`` messages) and, for a step a run processed but did not record (before the
      recorder connected, or before the node was killed), every measurement stamped in that step
      (a superset, so still a bound);
    * the control inputs the robots predicted with (``EstimateRecord.controls``: a robot's own
      odometry for its pose, a known-motion target's velocity), for each variable the first robot's
      (scenario order) that had one from samples, else one's gap fallback; a step no robot recorded
      predicts it with the gap fallback (zero velocity, :class:`~fgddf_ros.runtime.controls.ControlLimits`).

    Returns
    -------
    (scope, dict)
        The centralized scope and ``{step: EstimateRecord}`` (robot and rule ``centralized``, the
        scope's variables, stamped on the team's step grid) for every step from the first start to
        the last recorded step.
    """
    robots = [r for r in sc.robots if bag.estimates.get(r)]
    recs = {r: {} for r in robots}
    for r in robots:
        for e in bag.estimates[r]:
            recs[r].setdefault(e.step, e)   # the shutdown flush repeats the current step
    # the start step of each run of each node (no settings recorded: the first recorded step)
    starts = {r: sorted({st.start_step for st in bag.runs(r)}) or [min(recs[r])] for r in robots}
    meas, stamped = {}, {}
    for r in robots:
        # its intake turns message fields into engine measurements; its clock assigns stamps to steps
        rt = RobotRuntime(sc, r, settings=bag.settings.get(r))   # none recorded: the defaults
        build = (lambda m, rt=rt: rt.measurement(m.sensor, m.variables, m.landmark, m.value, m.cov))
        meas[r] = MeasurementIndex(bag.measurements.get(r, []), build)
        for m in bag.measurements.get(r, []):
            stamped.setdefault((r, rt.clock.step_of(m.stamp)), []).append(m)
    # the steps each run processed: from its start to the last step it recorded or sent a fusion message
    # of (a node killed after sending its step's messages did not publish that step's estimate)
    processed = {r: set() for r in robots}
    for r in robots:
        bounds = starts[r] + [float("inf")]
        sent = [m.step for (sender, _), msgs in bag.fusion.items() if sender == r for m in msgs]
        for s0, s1 in zip(bounds, bounds[1:]):
            mine = [k for k in list(recs[r]) + sent if s0 <= k < s1]
            if mine:
                processed[r].update(range(s0 + 1, max(mine) + 1))
    c = sc.make_centralized()
    first = min(min(s) for s in starts.values()) if starts else 0
    last = max((max(recs[r]) for r in robots), default=first)
    t0 = next((st.start_time for r in robots for st in bag.runs(r)), 0.0)   # the team's step grid
    names, dims = tuple(v.name for v in c.scope), tuple(v.dim for v in c.scope)

    gap = ControlIntake.for_scenario(sc, c.scope, StepClock(t0, sc.dt, 0.0, 0.0))

    def controls(k):
        """The team's controls of the prediction to step ``k`` (None: no controlled variable)."""
        if not gap.controlled:
            return None
        got, fallback, recorded = {}, {}, False
        for r in robots:
            rec = recs[r].get(k)
            if rec is None:
                continue
            ctl, gaps = recorded_controls(rec, c.scope)
            recorded = recorded or ctl is not None
            for v, u in (ctl or {}).items():
                (fallback if v.name in gaps else got).setdefault(v, u)
        if not recorded and any(k in recs[r] for r in robots):   # a bag from before the controls: as the nodes
            return None
        return {v: got.get(v) or fallback.get(v) or gap.gap_control(v) for v, _, _ in gap.controlled.values()}

    def record(k):
        mean, cov = c.moments()
        return EstimateRecord(robot="centralized", step=k, stamp=t0 + k * sc.dt, rule="centralized",
                              variables=names, dims=dims, mean=mean, cov=cov)
    out = {first: record(first)}
    for k in range(first + 1, last + 1):
        c.predict(controls=controls(k))
        ms = []
        for r in robots:
            if k in starts[r]:
                ms += [Measurement(LinearMeasurement([(v, np.eye(v.dim))], sc.specs[v].prior_cov,
                                                     name="prior of %s (%s started)" % (v.name, r)),
                                   sc.specs[v].prior_mean) for v in sc.robots[r].variables]
            if k in recs[r]:
                for key in recs[r][k].measurements:
                    m = meas[r].get(key, recs[r][k].stamp)
                    if m is None:
                        raise NoCentralizedReference("%s used measurement %s #%d at step %d, which the bag does "
                                                     "not hold (the recorder connected late?)"
                                                     % (r, key[0], key[1], k))
                    ms.append(m)
            elif k in processed[r]:
                ms += [meas[r].build(m) for m in stamped.get((r, k), [])]
        if ms:
            c.update(ms)
        out[k] = record(k)
    return c.scope, out


def compare_to_centralized(bag, sc, truth=None, estimates=None):
    """Per robot: worst direction against the centralized filter and RMSE ratios.

    ``estimates``: per robot, the estimates to compare (default: the bag's; e.g. a re-run's with
    another rule, :func:`~fgddf_ros.analysis.replay.rerun`). The centralized filter is the bag's.

    Returns ``{robot: {"worst_direction_max", "worst_direction_median", "steps",
    "rmse_to_centralized": {variable: ratio}, "target_rmse_to_centralized": ratio}}`` (the last pooled
    over the robot's targets, as the Monte Carlo's); raises :class:`NoCentralizedReference` when an
    estimate lists a measurement the bag does not hold. ``truth``: a :class:`~fgddf_ros.analysis.truth.Truth` for the
    RMSE ratios (none computed without it; the steps of each run after its prior, as the Monte Carlo's).
    """
    scope, cen = centralized_on_bag(bag, sc)
    out = {}
    estimates = bag.estimates if estimates is None else estimates
    for r in (r for r in sc.robots if estimates.get(r)):
        wd, sq_r, sq_c = [], {}, {}
        targets = {v.name for v in sc.robots[r].variables if v.kind.value == "target"} if r in sc.robots else set()
        # a run's first record is its prior, the centralized filter's too: its error (the prior's spread,
        # metres where the filters reach centimetres) would dominate the ratios; the Monte Carlo, too,
        # compares from step 1
        priors = {st.start_step for st in bag.runs(r)}
        for e in estimates[r]:
            if e.step not in cen:
                continue
            order = [sc.variable(n) for n in e.variables]
            idx = scope.indices(order)
            mu_c, P_c = cen[e.step].mean, cen[e.step].cov
            wd.append(worst_direction(e.cov, P_c[np.ix_(idx, idx)]))
            if truth is None or e.step in priors:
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
        own = sum(float(np.sum(sq_r[n])) for n in sq_r if n in targets)
        base = sum(float(np.sum(sq_c[n])) for n in sq_c if n in targets)
        # pooled over the robot's targets, as the Monte Carlo's target_rmse_to_centralized
        out[r]["target_rmse_to_centralized"] = float(np.sqrt(own / base)) if base > 0 else None
        out[r]["target_squared_errors"] = (own, base)   # (robot, centralized): pooled over runs by a study
    return out
