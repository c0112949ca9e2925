"""A robot's health, for its diagnostics (no ROS).

:class:`RobotHealth` is the policy of the fusion node's statuses: from a runtime's diagnostics
once per period, the robot's status and one per link, each a level (:data:`OK`, :data:`WARN`,
:data:`ERROR`, the values of ``diagnostic_msgs/DiagnosticStatus``), a message and key/value
pairs (docs/ros.md, "Diagnostics"). WARN for a link that fused nothing for more than
:data:`QUIET_WARN` s, more than :data:`REJECTION_RATE_WARN` rejections of a link in a period,
unauthenticated traffic, messages or measurements missing, steps predicted on the control
gap fallback or control samples rejected (odometry), positive acks after their step, a
neighbour whose settings differ; ERROR for a non-finite estimate and the trust errors below.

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
#: rejections of one link per diagnostics period above which the status is WARN
REJECTION_RATE_WARN = 5
#: seconds without a fused message of a link from which its status is WARN
QUIET_WARN = 1.0
#: status levels (``diagnostic_msgs/DiagnosticStatus``'s OK, WARN, ERROR)
OK, WARN, ERROR = 0, 1, 2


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


class HealthReport:
    """One period's statuses of a robot: ``level``, ``message`` and ``values`` (key/value pairs)
    of the robot, and ``links`` ``{peer: (level, message, values)}``."""

    __slots__ = ("level", "message", "values", "links")

    def __init__(self, level, message, values, links):
        self.level, self.message, self.values, self.links = level, message, values, links

    def link(self, peer):
        """``(level, message, values)`` of the link to ``peer``."""
        return self.links[peer]


class RobotHealth:
    """The statuses of one robot from its runtime's diagnostics, period by period.

    It keeps the counters' values of the last period (the growth per period is what the
    statuses judge) and the time each link last fused.

    Parameters
    ----------
    dt : float
        The scenario's step period [s] (quarantine times are shown in seconds).
    """

    def __init__(self, dt):
        self.dt = float(dt)
        self._last = {}    # (link, counter) -> value at the last period; (link, "since") -> last fusion
        self._trust = {}   # the same for trust_health

    def report(self, d, now, catchups=0, catchup_ends=None, peer_mismatch=None, finite=True):
        """This period's :class:`HealthReport`.

        Parameters
        ----------
        d : dict
            :meth:`~.robot.RobotRuntime.diagnostics`.
        now : float
            The robot's clock [s] (how long a link has been quiet).
        catchups : int
            Catch-ups after stalls (the node's loop).
        catchup_ends : dict or None
            ``{how: count}``: how each catch-up's wait for queued inputs ended.
        peer_mismatch : dict or None
            ``{peer: ["key: theirs ..., here ...", ...]}``: team-wide settings that differ.
        finite : bool
            Whether the robot's estimate is finite (ERROR if not).
        """
        peer_mismatch = peer_mismatch or {}
        kv = [("step", d["step"]), ("rule", d["rule"]), ("conservative", d["conservative"]),
              ("lambda", "%.6f" % d["lambda"]), ("unknown_sender", d["unknown_sender"]),
              ("steps_without_fusion", d["steps_without_fusion"]), ("catchups", catchups),
              ("early_steps", d["early_steps"])]
        kv += [("catchup_ends/%s" % k, v) for k, v in (catchup_ends or {}).items()]
        kv += [("measurements/%s" % k, v) for k, v in sorted(d["measurements"].items())]
        kv += [("controls/%s" % k, v) for k, v in sorted(d.get("controls", {}).items())]
        problems = self._problems(d, now, peer_mismatch)
        tvals, terrors, twarnings = trust_health(d, self.dt, self._trust)
        error = bool(terrors)
        problems = [(None, e) for e in terrors] + problems + twarnings
        per_link = {nb: [] for nb in d["links_runtime"]}
        for k, v in tvals:   # trust values of a link ("<peer>/...") go with the link too
            peer = k.split("/", 1)[0]
            if peer in per_link:
                per_link[peer].append((k, v))
        for nb, c in d["links_runtime"].items():
            lk = per_link[nb]
            for k, v in c.items():
                if k == "rejected_reasons":
                    lk += [("%s/rejected/%s" % (nb, r), n) for r, n in sorted(v.items())]
                elif k == "last_age":
                    lk.append(("%s/last_age" % nb, "none" if v is None else "%.3f" % v))
                else:
                    lk.append(("%s/%s" % (nb, k), v))
            om = d["links"][nb]["omega"]
            lk.append(("%s/omega" % nb, "none" if om is None else "%.6f" % om))
            lk.append(("%s/settings_mismatch" % nb, ", ".join(x.split(":")[0] for x in peer_mismatch.get(nb, []))
                       or "none"))
        for k, v in tvals:
            if k.split("/", 1)[0] not in per_link:
                kv.append((k, v))
        for nb in sorted(per_link):
            kv += per_link[nb]
        if not finite:
            problems.insert(0, (None, "non-finite estimate"))
            error = True
        texts = [t for _, t in problems]
        level = ERROR if error else (WARN if problems else OK)
        links = {}
        for nb, lk in per_link.items():
            mine = [t for peer, t in problems if peer == nb]
            links[nb] = (WARN if mine else OK, "; ".join(mine) if mine else "step %d" % d["step"], lk)
        return HealthReport(level, "step %d" % d["step"] + (": " + "; ".join(texts) if texts else ""), kv, links)

    def _problems(self, d, now, peer_mismatch):
        """What is wrong since the last period, as ``(peer, text)`` (``peer`` None: the robot)."""
        out = []

        def increase(key, value):   # growth of a counter since the last period
            return growth(self._last, key, value)

        for nb, c in d["links_runtime"].items():
            unauth = c["rejected_reasons"].get("unauthenticated", 0) + c["ack_unauthenticated"]
            if increase((nb, "fused"), c["fused"]) or (nb, "since") not in self._last:
                self._last[(nb, "since")] = now
            quiet = now - self._last[(nb, "since")]
            if d["communicates"] and d["step"] > 0 and quiet > QUIET_WARN:
                out.append((nb, "link %s fused nothing for %.1f s" % (nb, quiet)))
            n = increase((nb, "rejected"), c["rejected"] - unauth)
            if n > REJECTION_RATE_WARN:
                out.append((nb, "%d rejected from %s" % (n, nb)))
            n = increase((nb, "unauthenticated"), unauth)
            if n > 0:
                out.append((nb, "%d unauthenticated as %s" % (n, nb)))
            n = increase((nb, "missing"), c["missing"])
            if n > 0:
                out.append((nb, "%d messages from %s missing (lost, or dropped by a full subscriber queue)" % (n, nb)))
            n = increase((nb, "desync"), c["late_ack_fused"])
            if n > 0:
                out.append((nb, "%d positive acks from %s arrived after their step" % (n, nb)))
        for nb, diff in sorted(peer_mismatch.items()):
            if diff:
                out.append((nb, "settings of %s differ: %s" % (nb, "; ".join(diff))))
        n = increase("measurements_missing", d["measurements"].get("missing", 0))
        if n > 0:
            out.append((None, "%d measurements missing (lost, or dropped by a full subscriber queue)" % n))
        ctl = d.get("controls", {})
        n = increase("control_gaps", ctl.get("gap_steps", 0))
        if n > 0:   # predicted on the zero-velocity fallback: the odometry (or a target's twist) stalled or was lost
            out.append((None, "%d steps predicted with a control on the gap fallback (%d controls)"
                        % (n, increase("control_gap_controls", ctl.get("gap", 0)))))
        rejected = {k.split(":", 1)[1]: v for k, v in ctl.items() if k.startswith("rejected:")}
        n = increase("control_rejected", sum(rejected.values()))
        if n > 0:
            out.append((None, "%d control samples rejected (%s)" % (n, ", ".join(
                "%s %d" % kv for kv in sorted(rejected.items())))))
        return out
