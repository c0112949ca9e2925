"""Re-run the engine offline on what a bag recorded (no ROS needed).

:func:`reconstruct` feeds one robot's engine exactly the inputs its fusion node used
at each step - the controls (odometry) and measurements listed in each ``Estimate`` message, its own fusion
messages with the neighbours' acks, and the neighbours' messages it fused, in order -
and returns the estimates it then computes, to compare with the recorded ones (replay
equivalence). :func:`rerun` replays a whole team on the recorded measurements with
another rule or success probability (see :mod:`fgddf_ros.programs.cli`), stepped by the team driver
(:mod:`fgddf_ros.runtime.team`) with a bag's record as the delivery policy.
"""
from dataclasses import replace

import numpy as np

from .bagio import BagError
from .measurements import MeasurementIndex
from ..engine import FusionMessage
from ..runtime.controls import forget_gapped_links, recorded_controls
from ..runtime.delivery import RecordedDelivery
from ..runtime.robot import RobotRuntime
from ..runtime.team import TeamDriver, TeamMember


def _settings(bag, robot):
    """The :class:`~fgddf_ros.runtime.node_settings.NodeSettings` of each run of ``robot``'s node."""
    runs = bag.runs(robot)
    if not runs:
        raise BagError("bag %s has no settings of %s (topic /%s/settings)" % (bag.path, robot, robot))
    return runs


def _measurement_index(bag, rt, robot):
    """Engine measurements of ``robot`` by ``(source, seq)`` and time, built by the runtime's intake."""
    return MeasurementIndex(bag.measurements.get(robot, []),
                            lambda m: rt.measurement(m.sensor, m.variables, m.landmark, m.value, m.cov))


def _used(meas, rec, robot):
    """The engine measurements the estimate ``rec`` lists, from ``meas`` (a :class:`MeasurementIndex`)."""
    out = []
    for key in rec.measurements:
        m = meas.get(key, rec.stamp)
        if m is None:
            raise BagError("%s used measurement %s #%d at step %d, which the bag does not hold (the recorder "
                           "connected late?)" % (robot, key[0], key[1], rec.step))
        out.append((key, m))
    return out


def _fusion_index(bag, scope, sender, recipient):
    """Recorded messages ``sender -> recipient`` by (seq, step), variables resolved in ``scope`` (exact
    names): a restarted sender numbers its messages from 1 again, and a message is fused at its step."""
    return {(m.seq, m.step): FusionMessage(m.sender, m.recipient, m.step, m.rule,
                                           [scope.by_name(n) for n in m.variables], m.zeta, m.Lambda,
                                           seq=m.seq, stamp=m.stamp, header=m.header)
            for m in bag.fusion.get((sender, recipient), [])}


#: Replay tolerance: the largest difference between a recomputed and a recorded array,
#: relative to the array's scale ``max(1, max|recorded|)``. Why 1e-9 holds on any machine
#: (derivation in tests/analysis/test_bags.py::test_replay_equivalence and docs/ros.md): the CI
#: weight is solved to machine precision and every other operation is backward stable, so
#: recomputations on another CPU or BLAS differ by rounding amplified by the filter,
#: measured below 1e-12 on both supported stacks.
REPLAY_RTOL = 1e-9


def scaled_difference(a, b):
    """:math:`\\max|a-b| / \\max(1, \\max|b|)` (0 for empty arrays): the replay metric."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape:
        return float("inf")
    if a.size == 0:
        return 0.0
    return float(np.abs(a - b).max() / max(1.0, float(np.abs(b).max())))


class ReplayCheck:
    """How far one robot's offline recomputation is from what its node recorded.

    Attributes
    ----------
    robot : str
    steps, messages, steps_local : int
        Estimates, outgoing fusion messages and estimates of phase ``local`` (before fusion) compared.
    estimate_abs, message_abs : float
        Largest absolute difference (mean and covariance; information vector and matrix).
    scaled : float
        Largest :func:`scaled_difference` of any compared array; the check passes when it is
        at most :data:`REPLAY_RTOL`.
    worst : str
        Where ``scaled`` was reached (step and array).
    """

    def __init__(self, robot):
        self.robot = robot
        self.steps = self.messages = self.steps_local = 0
        self.estimate_abs = self.message_abs = self.scaled = 0.0
        self.worst = ""

    def compare(self, kind, step, what, computed, recorded):
        d = float(np.abs(np.asarray(computed) - np.asarray(recorded)).max()) if np.size(recorded) else 0.0
        if kind == "estimate":
            self.estimate_abs = max(self.estimate_abs, d)
        else:
            self.message_abs = max(self.message_abs, d)
        r = scaled_difference(computed, recorded)
        if r > self.scaled:
            self.scaled, self.worst = r, "step %d %s" % (step, what)

    @property
    def ok(self):
        return self.scaled <= REPLAY_RTOL

    def line(self):
        return ("%s: %d estimates (+ %d before fusion), %d messages; largest difference: estimates %.3g, "
                "messages %.3g (scaled %.3g%s; tolerance %.0e): %s"
                % (self.robot, self.steps, self.steps_local, self.messages, self.estimate_abs, self.message_abs,
                   self.scaled,
                   ", at " + self.worst if self.worst else "", REPLAY_RTOL, "equal" if self.ok else "DIFFERENT"))


def reconstruct(bag, sc, robot, check=None):
    """Offline estimates of ``robot`` from its recorded inputs: its measurements, its own
    messages with the acks its node applied (``EstimateRecord.confirmed``; in older bags the
    recorded acks), and the neighbours' messages it fused. Each run of the node (a restart is a
    new run, with its own recorded settings) is replayed from its own start step.

    Returns one :class:`~fgddf_ros.runtime.records.EstimateRecord` per recorded step: the recorded
    one with the offline mean and covariance (in its variable order) and phase ``replayed``. When a :class:`ReplayCheck` is given, every
    estimate and every outgoing message the engine builds is compared with the recorded
    one into it (nothing is asserted here: see :func:`check_replay`).
    """
    runs = _settings(bag, robot)
    out = []
    for i, st in enumerate(runs):
        end = runs[i + 1].start_step if i + 1 < len(runs) else None
        ests = [e for e in bag.estimates[robot] if e.step >= st.start_step and (end is None or e.step < end)]
        out += _reconstruct_run(bag, sc, robot, st, ests, check)
    return out


def _reconstruct_run(bag, sc, robot, st, estimates, check):
    """:func:`reconstruct` for one run of the node (its settings ``st``, its ``estimates``)."""
    rt = RobotRuntime(sc, robot, settings=st)
    agent = rt.agent
    meas = _measurement_index(bag, rt, robot)
    incoming = {nb: _fusion_index(bag, agent.scope, nb, robot) for nb in agent.links}
    mine = {nb: {m.step: m for m in bag.fusion.get((robot, nb), [])} for nb in agent.links}
    acks = {nb: {(a.step, a.seq): a.fused for a in bag.acks.get((nb, robot), [])} for nb in agent.links}
    local = {e.step: e for e in bag.local_estimates.get(robot, [])}   # phase "local": before fusion
    out = []
    for rec in estimates:
        k = rec.step
        if k > agent.step:
            if k != agent.step + 1:
                raise BagError("%s: estimate for step %d follows step %d; the bag is missing steps"
                               % (robot, k, agent.step))
            controls, gaps = recorded_controls(rec, agent.scope)   # the odometry the node used
            agent.predict(controls=controls or None)
            forget_gapped_links(agent, gaps)   # as the node did (RobotRuntime.tick)
            ms = [m for _, m in _used(meas, rec, robot)]
            if ms:
                agent.update(ms)
            if check is not None and k in local:   # the estimate the node published before fusing
                lidx = agent.scope.indices([agent.scope.by_name(n) for n in local[k].variables])
                mu, cov = agent.moments()
                check.steps_local += 1
                check.compare("estimate", k, "local mean", mu[lidx], local[k].mean)
                check.compare("estimate", k, "local covariance", cov[np.ix_(lidx, lidx)], local[k].cov)
            if rec.sent is not None:   # the node recorded what it sent: replay exactly that
                plan = [(nb, seq, mine[nb].get(k)) for nb, seq in rec.sent]
            else:                      # older bags: the messages the bag holds
                plan = [(nb, None, mine[nb][k]) for nb in agent.links if k in mine[nb]]
            for nb, seq, sent in plan:
                m = agent.outgoing(nb, stamp=sent.stamp if sent is not None else rec.stamp)
                if seq is not None and m.seq != seq:
                    raise BagError("%s: step %d: the engine numbers its message to %s %d, the node sent %d; "
                                   "the bag is missing steps" % (robot, k, nb, m.seq, seq))
                if sent is None:       # sent, but not recorded (the recorder connected late)
                    agent.confirm(m, any(r == nb and q == m.seq and d for r, q, d in rec.confirmed or []))
                    continue
                if check is not None:
                    check.messages += 1
                    check.compare("message", k, "zeta to %s" % nb, m.zeta, sent.zeta)
                    check.compare("message", k, "Lambda to %s" % nb, m.Lambda, sent.Lambda)
                if rec.confirmed is not None:   # what the node applied, in time (ack arrival order)
                    delivered = any(r == nb and q == m.seq and d for r, q, d in rec.confirmed)
                else:                           # older bags: the recorded acks (late ones included)
                    delivered = acks[nb].get((k, m.seq), False)
                agent.confirm(m, delivered)
            for sender, seq in rec.fused:
                if (seq, k) not in incoming[sender]:
                    raise BagError("%s: step %d fused %s's message seq %d, which the bag does not hold (the "
                                   "recorder connected to /%s/fusion/to_%s after it was sent?)"
                                   % (robot, k, sender, seq, sender, robot))
                agent.receive(incoming[sender][(seq, k)])
        order = [agent.scope.by_name(n) for n in rec.variables]
        idx = agent.scope.indices(order)
        mu, cov = agent.moments()
        mu, cov = mu[idx], cov[np.ix_(idx, idx)]
        if check is not None:
            check.steps += 1
            check.compare("estimate", k, "mean", mu, rec.mean)
            check.compare("estimate", k, "covariance", cov, rec.cov)
        out.append(replace(rec, mean=mu, cov=cov, phase="replayed", received=None))
    return out


def check_replay(bag, sc):
    """A :class:`ReplayCheck` per robot of the bag (recorded settings)."""
    checks = {}
    for robot in bag.robots:
        checks[robot] = ReplayCheck(robot)
        reconstruct(bag, sc, robot, checks[robot])
    return checks


class _RecordedRobot(TeamMember):
    """One robot of a bag in :func:`rerun`: at each step, the :class:`RobotRuntime` of the recorded
    run of its node that covers the step (a new runtime when a run starts, the old one finished
    and its records kept when it ends), fed the measurements the node used at that step, on an
    ideal network clock (everything at ``t_k`` + latency).

    Parameters
    ----------
    bag : BagData
    sc : Scenario
    name : str
    runs : list of (settings, start, end, estimates)
        The robot's runs: settings, the start step, the last recorded step and the recorded estimates.
    """

    def __init__(self, bag, sc, name, runs):
        self.bag, self.sc, self.name, self.runs = bag, sc, name, runs
        self.active = None   # [runtime, measurements by step, run index]
        self.estimates = []
        self.diagnostics = None   # of the last run finished

    def _switch(self, k):
        i = next((j for j, run in enumerate(self.runs) if run[1] < k <= run[2]), None)
        if self.active is not None and self.active[2] != i:
            self.close()
        if i is not None and self.active is None:
            st, start, end, ests = self.runs[i]
            rt = RobotRuntime(self.sc, self.name, settings=st)
            idx = _measurement_index(self.bag, rt, self.name)
            self.active = [rt, {rec.step: (_used(idx, rec, self.name), recorded_controls(rec, rt.scope))
                                for rec in ests}, i]

    def close(self):
        """Finish the current run (its last step's record, its diagnostics)."""
        if self.active is None:
            return
        rt = self.active[0]
        rt.flush()
        self.estimates += rt.take_finished()
        self.diagnostics = rt.diagnostics()
        self.active = None

    def step(self, k):
        self._switch(k)
        if self.active is None or self.active[0].agent.step >= k:
            return []
        rt, inputs = self.active[0], self.active[1]
        used, (controls, gaps) = inputs.get(k, ([], ({}, ())))   # a step not recorded: the gap fallback
        for key, m in used:
            rt.queue_measurement(rt.step_time(k), key[0], key[1], m)
        if controls is None or controls:   # (None: recorded before the controls; {}: none to give)
            rt.preset_controls(k, controls, gaps)
        msgs, _ = rt.tick(rt.step_time(k) + rt.latency)
        self.estimates += rt.take_finished()
        return msgs

    def receive(self, msg, k):
        """The runtime's :class:`~fgddf_ros.runtime.records.Ack` (or None); the node's own drop draw."""
        if self.active is None:
            return None
        rt = self.active[0]
        return rt.on_fusion_message(msg, rt.step_time(k) + rt.latency)

    def acknowledge(self, msg, arrived, reply, k):
        if reply is not None and self.active is not None:
            rt = self.active[0]
            rt.on_ack(reply, rt.step_time(k) + rt.latency)


def rerun(bag, sc, rule=None, success_prob=None, seed=None, conservative=None):
    """Replay the whole team on the bag's recorded measurements through the same
    :class:`~fgddf_ros.runtime.robot.RobotRuntime` the nodes use, on an ideal network clock.

    The team driver (:class:`~fgddf_ros.runtime.team.TeamDriver`) steps the robots: each robot
    gets, at each step, the measurements its node used at that step; fusion messages are
    delivered within the step, the success probability is drawn per message by the recipient's
    runtime as online. Each run of a node (a restart is a new run, with its recorded start step
    and incarnation) is a new runtime from its start to its last recorded step; while a robot has
    no run, messages to it are lost, as they were (the delivery policy
    :class:`~fgddf_ros.runtime.delivery.RecordedDelivery`). Defaults: the recorded settings; each
    step is processed at its time (``sensor_min_period`` 0). Returns ``(estimates, settings,
    diagnostics)``: :class:`~fgddf_ros.runtime.records.EstimateRecord` lists shaped like
    :attr:`BagData.estimates`, :class:`~fgddf_ros.runtime.node_settings.NodeSettings` like
    :attr:`BagData.settings` (each
    robot's last run) and each robot's last run's diagnostics.
    """
    robots = [r for r in sc.robots if r in bag.estimates]
    given = {"rule": rule or None, "conservative": conservative or None, "success_prob": success_prob, "seed": seed}
    given = {k: v for k, v in given.items() if v is not None}   # the others: as recorded
    runs, settings = {}, {}
    for r in robots:
        recorded = _settings(bag, r)
        runs[r] = []
        for i, rec_st in enumerate(recorded):
            st = replace(rec_st, sensor_min_period=0.0, **given)
            start = st.start_step
            end = recorded[i + 1].start_step if i + 1 < len(recorded) else None
            ests = [e for e in bag.estimates[r] if e.step > start and (end is None or e.step < end)]
            if ests:   # a run that recorded no step (killed during its set-up) is left out
                runs[r].append((st, start, ests[-1].step, ests))
        settings[r] = runs[r][-1][0] if runs[r] else bag.settings[r]
    robots = [r for r in robots if runs[r]]
    last = min(runs[r][-1][2] for r in robots)
    members = [_RecordedRobot(bag, sc, r, runs[r]) for r in robots]
    up = RecordedDelivery({r: [(run[1], run[2]) for run in runs[r]] for r in robots})
    first = min(runs[r][0][1] for r in robots) + 1
    TeamDriver(members, up, last + 1 - first, first=first).run()
    for m in members:
        m.close()
    out = {m.name: m.estimates for m in members}
    diagnostics = {m.name: m.diagnostics for m in members if m.diagnostics is not None}
    return out, settings, diagnostics
