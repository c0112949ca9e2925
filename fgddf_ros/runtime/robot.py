"""What a robot's fusion node does on each tick and each message, without ROS.

The ROS node (:mod:`fgddf_ros.ros.fusion_node`) only converts messages and calls this
class under a lock; tests and replay drive it with plain objects and explicit times.

Time and steps. All robots share ``start_time`` (ROS time of step 0) and ``dt``; step
``k`` is valid at ``t_k = start_time + k dt``. A robot processes step ``k`` at
``t_k + latency`` (to let that step's measurements arrive): it predicts, adds the
measurements stamped in ``(t_{k-1}, t_k]``, publishes its fusion messages for step
``k`` and fuses its neighbours' step-``k`` messages until ``t_{k+1} - late_margin``.
No robot waits for another: there is no barrier.

Message rule (every case is counted per link in :attr:`RobotRuntime.links`):

* the link's success probability is applied first to every received fusion message
  (seeded per link): a dropped message changes nothing (``dropped``);
* a message for a later step is buffered until the robot reaches it
  (``future_buffered``; at most ``max_buffer`` per link, else ``future_overflow``);
* a message for an earlier step (``stale``), or for the current step after
  ``t_{k+1} - late_margin`` (``late``), is not fused;
* a second message for a step already fused is a ``duplicate``; invalid content is
  rejected by the engine with its reason (:data:`~fgddf_ros.engine.REJECT_REASONS`);
* every fusion message that is not a duplicate gets an ack saying whether it was
  fused. The sender adds its own message to the channel filter only on a positive ack
  received while it is still in that step; a positive ack that arrives later is
  counted as ``late_ack_fused`` (the two channel filters then differ).

Measurements stamped at or before the step already processed are ``stale`` and
counted; invalid ones are rejected with a reason.
"""
import math
from collections import defaultdict

import numpy as np

from ..engine import Measurement, MessageError
from ..engine.errors import FgddfError, InputError
from ..engine.models import LinearMeasurement, RangeBearing

#: time tolerance [s]: ROS stamps are integer nanoseconds and epoch-sized doubles resolve ~0.2 us,
#: so a stamp "at t_k" may differ from start_time + k dt by that much
TIME_EPS = 1e-4

LINK_COUNTERS = ("sent", "acked_fused", "acked_not_fused", "received", "fused", "dropped", "stale",
                 "late", "future_buffered", "future_overflow", "duplicate", "rejected", "late_ack",
                 "late_ack_fused")


class MeasurementRejected(InputError):
    """A measurement message was rejected; :attr:`reason` is its counter key."""

    def __init__(self, reason, detail):
        self.reason = reason
        super().__init__("%s: %s" % (reason, detail))


_REASON_OF = {"ShapeError": "wrong_dims", "NonFiniteError": "non_finite", "NotSymmetricError": "not_symmetric",
              "NotPositiveDefiniteError": "not_positive_definite"}


class Ack:
    """The answer to one fusion message (mirrors ``fgddf_ros/FusionAck``)."""

    __slots__ = ("sender", "recipient", "step", "seq", "fused", "reason", "stamp")

    def __init__(self, sender, recipient, step, seq, fused, reason="", stamp=0.0):
        self.sender, self.recipient, self.step, self.seq = sender, recipient, int(step), int(seq)
        self.fused, self.reason, self.stamp = bool(fused), reason, float(stamp)

    def __repr__(self):
        return "Ack(%s->%s step %d seq %d fused=%s %s)" % (self.sender, self.recipient, self.step,
                                                           self.seq, self.fused, self.reason)


class StepRecord:
    """What the robot estimated at one step, and from which inputs (for the Estimate message)."""

    __slots__ = ("step", "stamp", "mean", "cov", "variables", "deflation", "fused", "measurements",
                 "fused_omegas")

    def __init__(self, step, stamp, variables):
        self.step, self.stamp, self.variables = step, stamp, variables
        self.mean = self.cov = None
        self.deflation = 1.0
        self.fused = []           # (sender, seq) in fusion order
        self.measurements = []    # (source, seq) in update order
        self.fused_omegas = []    # hs_ci's omega of each fused message (NaN otherwise)


class RobotRuntime:
    """The per-robot schedule and book-keeping of a fusion node.

    Parameters
    ----------
    scenario : Scenario
    robot : str
    rule, conservative : str, optional
        Default: the scenario's.
    success_prob : float, optional
        Probability that a received fusion message is kept. Default: the scenario's.
    seed : int
        Seeds the per-link drop draws.
    start_time : float
        ROS time [s] of step 0, shared by all robots.
    latency, late_margin : float, optional
        Seconds; default ``0.3 dt`` each (see the module docstring).
    max_buffer : int
        Future messages kept per link.
    """

    def __init__(self, scenario, robot, rule=None, conservative=None, success_prob=None, seed=0,
                 start_time=0.0, latency=None, late_margin=None, max_buffer=10):
        self.sc = scenario
        self.robot = robot
        self.agent = scenario.make_agent(robot, rule=rule, conservative=conservative)
        self.dt = scenario.dt
        self.start_time = float(start_time)
        self.max_buffer = int(max_buffer)
        self.latency = 0.3 * self.dt if latency is None else float(latency)
        self.late_margin = 0.3 * self.dt if late_margin is None else float(late_margin)
        self.success_prob = scenario.success_prob if success_prob is None else float(success_prob)
        if not 0.0 <= self.success_prob <= 1.0:
            raise InputError("success_prob must be in [0, 1], got %r" % (self.success_prob,))
        order = list(scenario.robots)
        self.drop_rng = {nb: np.random.default_rng([int(seed), order.index(nb), order.index(robot)])
                         for nb in self.agent.links}
        self.links = {nb: dict.fromkeys(LINK_COUNTERS, 0) for nb in self.agent.links}
        for nb in self.links:
            self.links[nb]["rejected_reasons"] = defaultdict(int)
            self.links[nb]["last_age"] = None
        self.unknown_sender = 0
        self.meas_counts = defaultdict(int)    # accepted, stale, rejected:<reason>
        self.future = {nb: {} for nb in self.agent.links}
        self.pending = []                      # (stamp, source, seq, Measurement)
        self.models = self._model_table()
        self.record = StepRecord(0, self.step_time(0), self.agent.scope)
        self._fill_record()
        self.finished = []                     # StepRecords waiting to be published
        self.steps_without_fusion = 0          # steps caught up after a stall (no fusion phase)

    # -- time --------------------------------------------------------------------------
    def step_time(self, k):
        """ROS time at which step ``k`` is valid."""
        return self.start_time + k * self.dt

    def due_step(self, now):
        """The latest step whose processing time has come at ``now``."""
        return int(math.floor((now - self.latency - self.start_time) / self.dt + TIME_EPS / self.dt))

    def next_tick(self):
        """ROS time at which the next step is to be processed."""
        return self.step_time(self.agent.step + 1) + self.latency

    # -- measurements ------------------------------------------------------------------
    def _model_table(self):
        table = {}
        for sensor in self.sc.robots[self.robot].sensors:
            for i, m in enumerate(sensor.models):
                lm = i if sensor.kind == "range_bearing_landmarks" else -1
                table[(sensor.kind, tuple(v.name for v in m.variables), lm)] = m
        return table

    def measurement(self, sensor, variables, landmark, value, covariance):
        """An engine :class:`Measurement` from message fields, with the message's noise R.

        Raises :class:`InputError` (with a reason in ``args``) for an unknown sensor,
        wrong sizes, non-finite values or a non-SPD covariance.
        """
        key = (sensor, tuple(variables), int(landmark))
        base = self.models.get(key)
        if base is None:
            raise MeasurementRejected("unknown_sensor", "%s on (%s), landmark %d is not a sensor of %s"
                                      % (sensor, ", ".join(variables), landmark, self.robot))
        d = base.dim
        R = np.asarray(covariance, dtype=float)
        if R.size != d * d:
            raise MeasurementRejected("wrong_dims", "covariance has %d entries, expected %d" % (R.size, d * d))
        R = R.reshape(d, d)
        if np.array_equal(R, base.R):
            model = base
        else:
            ck = (key, R.tobytes())
            model = self.models.get(ck)
            if model is None:
                model = self._with_noise(base, R)
                self.models[ck] = model
        return Measurement(model, value)

    @staticmethod
    def _with_noise(base, R):
        if isinstance(base, LinearMeasurement):
            return LinearMeasurement(list(zip(base.variables, base.H_blocks)), R, name=base.name)
        if isinstance(base, RangeBearing):
            if base.target is None:
                return RangeBearing(base.pose, R, landmark=base.landmark, name=base.name)
            return RangeBearing(base.pose, R, target=base.target, target_xy=base.target_xy, name=base.name)
        raise InputError("cannot change the noise of %r" % (base,))

    def on_measurement(self, stamp, source, seq, sensor, variables, landmark, value, covariance):
        """Queue a measurement for the step that contains ``stamp``; returns a status string."""
        try:
            m = self.measurement(sensor, variables, landmark, value, covariance)
        except FgddfError as e:
            reason = getattr(e, "reason", None) or _REASON_OF.get(type(e).__name__, type(e).__name__)
            self.meas_counts["rejected:" + reason] += 1
            return "rejected: %s" % e
        if stamp <= self.step_time(self.agent.step) + TIME_EPS:
            self.meas_counts["stale"] += 1
            return "stale"
        self.pending.append((float(stamp), source, int(seq), m))
        self.meas_counts["accepted"] += 1
        return "queued"

    # -- ticks ---------------------------------------------------------------------------
    def _fill_record(self):
        """Copy the current estimate into the current step's record (when the step is finished)."""
        mu, cov = self.agent.filter.moments()
        self.record.mean, self.record.cov = mu.copy(), cov.copy()
        self.record.deflation = self.agent.lam

    def _finish(self, rec):
        """Fill ``rec`` with the current estimate and queue it for publishing."""
        self._fill_record()
        self.finished.append(rec)

    def tick(self, now):
        """Process every step that is due at ``now``.

        Returns ``(outgoing, acks)``: the fusion messages to publish for the new step
        and the acks of buffered messages fused now. Finished steps are appended to
        :attr:`finished` (publish their estimates, then clear it).
        """
        due = self.due_step(now)
        if due <= self.agent.step:
            return [], []
        self._finish(self.record)
        while self.agent.step < due:
            k = self.agent.step + 1
            self.agent.predict()
            t_k = self.step_time(k)
            use = [p for p in self.pending if p[0] <= t_k + TIME_EPS]
            self.pending = [p for p in self.pending if p[0] > t_k + TIME_EPS]
            rec = StepRecord(k, t_k, self.agent.scope)
            if use:
                use.sort(key=lambda p: (p[0], p[1], p[2]))
                try:
                    self.agent.update([p[3] for p in use])
                    rec.measurements = [(p[1], p[2]) for p in use]
                except FgddfError as e:   # e.g. a range-bearing singularity: drop the batch, count it
                    self.meas_counts["rejected:%s" % type(e).__name__] += len(use)
            self.record = rec
            if k < due:                  # a skipped step: no fusion phase
                self.steps_without_fusion += 1
                self._finish(rec)
        outgoing = []
        if self.agent.rule.communicates:
            for nb in self.agent.links:
                msg = self.agent.outgoing(nb, stamp=self.step_time(due))
                self.links[nb]["sent"] += 1
                outgoing.append(msg)
        acks = []
        for nb, buf in self.future.items():
            for step in sorted(s for s in buf if s <= due):   # later steps stay buffered
                msg = buf.pop(step)
                if step == due:
                    acks.append(self._fuse(msg, now))
                else:
                    self.links[nb]["stale"] += 1
                    acks.append(self._ack(msg, False, "stale", now))
        return outgoing, acks

    def take_finished(self):
        """The finished step records to publish (oldest first); clears the list."""
        out, self.finished = self.finished, []
        return out

    def newest_pending_stamp(self):
        """Stamp of the latest queued measurement, None if none is queued."""
        return max((p[0] for p in self.pending), default=None)

    def flush(self):
        """Finish the current step (at shutdown): its estimate goes to :attr:`finished`."""
        self._finish(self.record)

    # -- fusion messages ---------------------------------------------------------------
    def _ack(self, msg, fused, reason, now):
        return Ack(self.robot, msg.sender, msg.step, msg.seq, fused, reason, now)

    def _link_counters(self, sender):
        """The counters of ``sender``'s link, or None (counted as unknown sender)."""
        c = self.links.get(sender)
        if c is None:
            self.unknown_sender += 1
            self.agent.reject(sender, "unknown_sender")
        return c

    def _rejected(self, c, sender, reason, counted_by_engine=False):
        c["rejected"] += 1
        c["rejected_reasons"][reason] += 1
        if not counted_by_engine:
            self.agent.reject(sender, reason)

    def on_fusion_message(self, msg, now):
        """Handle a received engine :class:`FusionMessage`; returns the :class:`Ack` or None."""
        c = self._link_counters(msg.sender)
        if c is None:
            return None
        c["received"] += 1
        c["last_age"] = now - msg.stamp
        if msg.recipient != self.robot:
            self._rejected(c, msg.sender, "wrong_recipient")
            return None
        if self.success_prob < 1.0 and not self.drop_rng[msg.sender].random() < self.success_prob:
            c["dropped"] += 1
            return self._ack(msg, False, "dropped", now)
        step = self.agent.step
        if msg.step > step:
            buf = self.future[msg.sender]
            if msg.step in buf or len(buf) >= self.max_buffer:
                c["future_overflow"] += 1
                return self._ack(msg, False, "future_overflow", now)
            buf[msg.step] = msg
            c["future_buffered"] += 1
            return None
        if msg.step < step:
            c["stale"] += 1
            return self._ack(msg, False, "stale", now)
        if now > self.step_time(step + 1) - self.late_margin:
            c["late"] += 1
            return self._ack(msg, False, "late", now)
        return self._fuse(msg, now)

    def on_undecodable(self, sender, recipient, step, seq, reason, now):
        """Count a fusion message that could not even be decoded; returns its negative Ack."""
        c = self._link_counters(sender)
        if c is None:
            return None
        c["received"] += 1
        self._rejected(c, sender, reason)
        return Ack(self.robot, sender, step, seq, False, reason, now)

    def _fuse(self, msg, now):
        c = self.links[msg.sender]
        try:
            info = self.agent.receive(msg)
        except MessageError as e:
            if e.reason == "duplicate":
                c["duplicate"] += 1
                return None
            self._rejected(c, msg.sender, e.reason, counted_by_engine=True)
            return self._ack(msg, False, e.reason, now)
        c["fused"] += 1
        self.record.fused.append((msg.sender, msg.seq))
        self.record.fused_omegas.append(info.get("omega", float("nan")))
        return self._ack(msg, True, "", now)

    def on_ack(self, ack, now):
        """Handle an ack of one of this robot's messages; returns a status string."""
        c = self.links.get(ack.sender)
        if c is None or ack.recipient != self.robot:
            self.unknown_sender += 1
            return "unknown"
        link = self.agent.links[ack.sender]
        out = link.outbox
        if out is not None and ack.step == out.step == self.agent.step and ack.seq == out.seq \
                and not link.confirmed:
            self.agent.confirm(out, ack.fused)
            c["acked_fused" if ack.fused else "acked_not_fused"] += 1
            return "confirmed"
        c["late_ack"] += 1
        if ack.fused:
            c["late_ack_fused"] += 1
        return "late"

    # -- reading -------------------------------------------------------------------------
    def diagnostics(self):
        """Counters, lambda and omega as a plain dict."""
        d = self.agent.diagnostics()
        d["links_runtime"] = {nb: {k: (dict(v) if isinstance(v, defaultdict) else v) for k, v in c.items()}
                              for nb, c in self.links.items()}
        d["measurements"] = dict(self.meas_counts)
        d["unknown_sender"] = self.unknown_sender
        d["steps_without_fusion"] = self.steps_without_fusion
        return d
