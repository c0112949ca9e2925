"""What the trust mechanisms say about a robot's health, for its diagnostics (no ROS).

:func:`trust_health` turns a runtime's diagnostics (:meth:`.robot.RobotRuntime.diagnostics`)
into key/value pairs and the problems a status must show:

* ERROR while the robot's own measurements disagree with its estimate (the lock-in signal of
  :class:`~fgddf_ros.engine.trust.OwnDataMonitor`: most of a variable's own measurements gated
  in at least :data:`LOCKIN_ERROR_SHARE` of the recent steps), and in the period of a
  re-initialisation;
* WARN while the robot's own normalized innovations over the last ``consistency_window`` steps
  exceed their chi-square quantile (its own R or Q is too small for its data);
* WARN while a neighbour is quarantined (named, with the reason and the time left), and for
  traffic that looks replayed: a duplicate (a second message of a step and link, which no node
  sends) or more than :data:`STALE_WARN` stale messages of a link in one period.
"""

#: share of recent steps gating a variable's own measurements from which the status is ERROR
LOCKIN_ERROR_SHARE = 0.3
#: stale messages of one link per diagnostics period above which the status is WARN
STALE_WARN = 5


def growth(state, key, value):
    """How much counter ``key`` grew since the last call (``state`` keeps the last values, updated
    in place): the per-period increase the diagnostics report."""
    before = state.get(key, 0)
    state[key] = value
    return value - before


def trust_health(d, dt, previous):
    """``(values, errors, warnings)`` of diagnostics ``d``: ``values`` key/value pairs, ``errors``
    texts, ``warnings`` ``(peer, text)`` pairs (``peer`` None: about the robot itself).

    Parameters
    ----------
    d : dict
        :meth:`~.robot.RobotRuntime.diagnostics` (its ``trust`` entry None: no trust checks).
    dt : float
        Step period [s] (quarantine times are shown in seconds).
    previous : dict
        Counter values at the last call, updated in place (the growth per period).
    """
    values, errors, warnings = [], [], []

    def increase(key, value):
        return growth(previous, key, value)

    for nb, c in sorted(d.get("links_runtime", {}).items()):
        n = increase((nb, "duplicate"), c.get("duplicate", 0))
        s = increase((nb, "stale"), c.get("stale", 0))
        if n > 0 or s > STALE_WARN:
            warnings.append((nb, "%d duplicate and %d stale messages from %s in one period (replayed or delayed "
                                 "traffic)" % (n, s, nb)))
    t = d.get("trust")
    if t is None:
        return values, errors, warnings
    for nb, lt in sorted(t["links"].items()):
        values.append(("%s/quarantined" % nb, "%.1f s" % (lt["remaining"] * dt) if lt["quarantined"] else "no"))
        values.append(("%s/quarantines" % nb, lt["quarantines"]))
        values += [("%s/trust_failures/%s" % (nb, r), n) for r, n in sorted(lt["failures"].items())]
        if lt["quarantined"] and not lt["recovering"]:
            warnings.append((nb, "%s quarantined for %.1f s more after repeated %s" % (nb, lt["remaining"] * dt,
                                                                                   lt["reason"])))
    values.append(("reinitializations", t["reinitializations"]))
    last = t["reinitialized"][-1] if t["reinitialized"] else None
    values.append(("reinitialized", "none" if last is None else "%s at step %d" % (", ".join(last[1]), last[0])))
    shares = t["gated_share"]
    values += [("gated_share/%s" % v, "%.2f" % x) for v, x in sorted(shares.items())]
    bad = sorted(v for v, x in shares.items() if x >= LOCKIN_ERROR_SHARE)
    if bad:
        errors.append("own measurements disagree with the estimate of %s (gated in %s of recent steps)"
                      % (", ".join(bad), ", ".join("%.0f%%" % (100 * shares[v]) for v in bad)))
    own = t.get("own_nis")
    values.append(("own_nis", "ok" if own is None else "%.1f for %d dims" % tuple(own)))
    if own is not None:
        warnings.append((None, "own measurements' innovations too large over the recent steps (NIS %.1f for %d "
                                 "dims): this robot's R or Q may be too small for its sensors" % tuple(own)))
    if increase("reinitializations", t["reinitializations"]) > 0 and last is not None:
        errors.append("re-initialised %s after a lock-in (own measurements gated persistently); links "
                      "sharing them restart by intersection" % ", ".join(last[1]))
    return values, errors, warnings


#: diagnostic_updater task names of the fusion and Vicon nodes -> the key analysis uses
_TASK_KEYS = {"status": "fgddf/%s", "measurements": "fgddf_vicon/%s", "step rate": "fgddf/%s/step_rate"}


def status_key(name, hardware_id):
    """The key under which analysis files a ``/diagnostics`` status: ``fgddf/<robot>`` for a fusion
    node's robot status, ``fgddf/<robot>/link/<peer>`` for one of its links,
    ``fgddf/<robot>/step_rate`` for its frequency check and ``fgddf_vicon/<robot>`` for a Vicon
    node's status. diagnostic_updater names a status ``<node>: <task>`` (``robot2/fusion: status``);
    bags recorded before it name them ``fgddf/robot2`` (kept as they are), and so are statuses of
    other nodes."""
    node, sep, task = name.partition(": ")
    if not sep or not hardware_id:
        return name
    if task.startswith("link "):
        return "fgddf/%s/link/%s" % (hardware_id, task[5:])
    fmt = _TASK_KEYS.get(task)
    return fmt % hardware_id if fmt else name


def aggregator_config(robots):
    """A diagnostic_aggregator analyzer configuration (``analyzers:``) that shows a team's status per
    robot and per link in rqt_robot_monitor: under ``fgddf_ros/<robot>``, ``Fusion`` (the robot's
    status and its step-rate check), ``Links`` (one entry per neighbour) and ``Vicon``. Its
    GenericAnalyzers match the names diagnostic_updater gives the nodes' statuses (``<node>: <task>``,
    the nodes in the robot's namespace as ``robot.launch`` starts them)."""
    per_robot = {}
    for r in robots:
        per_robot[r] = {
            "type": "diagnostic_aggregator/AnalyzerGroup", "path": r,
            "analyzers": {
                "fusion": {"type": "diagnostic_aggregator/GenericAnalyzer", "path": "Fusion",
                           "startswith": ["%s/fusion: status" % r, "%s/fusion: step rate" % r]},
                "links": {"type": "diagnostic_aggregator/GenericAnalyzer", "path": "Links",
                          "startswith": ["%s/fusion: link " % r]},
                "vicon": {"type": "diagnostic_aggregator/GenericAnalyzer", "path": "Vicon",
                          "startswith": ["%s/vicon: " % r]},
            }}
    return {"analyzers": {"fgddf_ros": {"type": "diagnostic_aggregator/AnalyzerGroup", "path": "fgddf_ros",
                                        "analyzers": per_robot}}}
