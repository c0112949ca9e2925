"""What a robot's fusion node does on each tick and each message, without ROS.

:class:`RobotRuntime` composes the team clock (:mod:`.clock`), the measurement intake
(:mod:`.intake`), the message protocol (:mod:`.protocol`) and the counters
(:mod:`.counters`) around one engine :class:`~fgddf_ros.engine.Agent`. The ROS node
(:mod:`fgddf_ros.ros.fusion_node`) only converts messages and calls it under a lock;
tests and replay drive it with plain objects and explicit times.

A robot processes step ``k`` at ``t_k + latency`` (earlier once its inputs are in, with
``sensor_min_period``: :meth:`RobotRuntime.ready`): it predicts, adds the measurements
stamped in ``(t_{k-1}, t_k]``, publishes its fusion messages for step ``k`` and fuses its
neighbours' step-``k`` messages until it processes step ``k + 1`` (less ``late_margin``). No robot waits for
another: there is no barrier. Step ``k``'s :class:`~.records.EstimateRecord` is finished
when step ``k + 1`` starts (or at shutdown, :meth:`RobotRuntime.flush`; with ``sensor_min_period``, as
soon as every message and ack of the step is in: :meth:`RobotRuntime.close_window`); a record of phase
``local`` (prediction and the step's measurements, before any fusion) is ready at once
(:meth:`RobotRuntime.take_local`), so a consumer need not wait for the fusion window.
"""
from collections import defaultdict
from dataclasses import replace

import numpy as np

from ..engine.errors import FgddfError
from .clock import TIME_EPS, StepClock
from .controls import ControlIntake, forget_gapped_links
from .counters import Counters
from .intake import MeasurementIntake
from .node_settings import NodeSettings, SettingsError
from .protocol import MessageProtocol, drop_generators
from .records import EstimateRecord


class RobotRuntime:
    """The per-robot schedule and book-keeping of a fusion node.

    Parameters
    ----------
    scenario : Scenario
    robot : str
    settings : NodeSettings, optional
        The node's settings (:class:`~.node_settings.NodeSettings`, for ``robot``). Without them,
        ``NodeSettings.for_robot(scenario, robot, **values)``: the fields given as keywords, the
        defaults for the others.
    max_buffer : int
        Future messages kept per link.
    **values
        Fields of :class:`~.node_settings.NodeSettings` (only without ``settings``). Those the
        runtime uses: ``rule``, ``conservative``, ``cf_fallback``, ``cf_resend``, ``ci_criterion`` (the agent);
        ``success_prob``, ``seed`` (the per-link drop draws); ``start_time``, ``latency``,
        ``late_margin`` (the step clock, see the module docstring); ``sensor_min_period``: 0
        processes every step at its time; above 0, :meth:`tick` processes the next step as soon
        as its inputs are final (:meth:`ready`): every sensor (but those silent for
        :data:`~.intake.SILENT_STEPS` steps) has delivered a measurement stamped in
        :math:`(t_k - \\text{sensor\\_min\\_period}, t_k]` and every neighbour's
        step-:math:`(k-1)` message is in. The result is the one of processing at :math:`t_k +`
        latency with the same inputs; it comes earlier. A step's fused record is likewise
        finished as soon as nothing can change it (:meth:`close_window`). ``start_step``: the
        step of the team grid the robot starts from (its prior); the first step processed is the
        next one (a robot that starts late, or restarts, joins at the grid step due).
        ``incarnation``: random id of this run of the robot, carried by its fusion messages.

    Raises
    ------
    SettingsError
        A value is invalid, or ``settings`` are another robot's or for another dt than the scenario's (named).
    """

    def __init__(self, scenario, robot, settings=None, max_buffer=10, **values):
        if settings is None:   # the offline tools: each step processed at its time, unless asked
            values.setdefault("sensor_min_period", 0.0)
            settings = NodeSettings.for_robot(scenario, robot, **values)
        elif values:
            raise TypeError("RobotRuntime: give settings or %s, not both" % ", ".join(sorted(values)))
        if settings.robot != robot:
            raise SettingsError("robot", "the settings are %s's, not %s's" % (settings.robot, robot))
        if settings.dt != scenario.dt:
            raise SettingsError("dt", "%r, the scenario's is %r" % (settings.dt, scenario.dt))
        self.settings = settings
        self.sc = scenario
        self.robot = robot
        self.agent = scenario.make_agent(robot, rule=settings.rule, conservative=settings.conservative,
                                         ci_criterion=settings.ci_criterion, cf_fallback=settings.cf_fallback,
                                         cf_resend=settings.cf_resend,
                                         incarnation=settings.incarnation, start_step=settings.start_step)
        self.clock = StepClock(settings.start_time, scenario.dt, settings.latency, settings.late_margin)
        self.early_steps = 0                   # steps processed before their time (ready)
        self.counters = Counters(self.agent.links)
        self.intake = MeasurementIntake(scenario, robot, self.clock, self.counters)
        self.intake.start_step = self.agent.step
        self.controls = ControlIntake.for_scenario(scenario, self.agent.scope, self.clock)
        self.controls.start_step = self.agent.step
        self.protocol = MessageProtocol(self.agent, self.clock, self.counters, settings.success_prob,
                                        drop_generators(scenario, robot, self.agent.links, settings.seed), max_buffer,
                                        self._record_fused, scenario.integrity.future_steps,
                                        self._record_confirmed)
        self.nis = scenario.integrity.nis
        self.record = self._new_record(self.agent.step)
        self._fill_record()
        self.finished = []                     # EstimateRecords waiting to be published
        self.closed = False                    # the current step's record is finished (close_window)
        self.local = []                        # records of phase local, not yet taken

    # -- clock (delegated) ------------------------------------------------------------------
    @property
    def dt(self):
        return self.clock.dt

    @property
    def start_time(self):
        return self.clock.start_time

    @property
    def latency(self):
        return self.clock.latency

    @property
    def late_margin(self):
        return self.clock.late_margin

    def step_time(self, k):
        """ROS time at which step ``k`` is valid."""
        return self.clock.step_time(k)

    def due_step(self, now):
        """The latest step whose processing time has come at ``now``."""
        return self.clock.due_step(now)

    def next_tick(self):
        """ROS time at which the next step is to be processed."""
        return self.clock.process_time(self.agent.step + 1)

    # -- what the node needs of the engine (read-only) --------------------------------------
    @property
    def step(self):
        """The last step processed (the prior's step before the first)."""
        return self.agent.step

    @property
    def scope(self):
        """The robot's :class:`~fgddf_ros.engine.Scope` (its variables, in state order)."""
        return self.agent.scope

    @property
    def neighbours(self):
        """The robot's neighbours' names, in the scenario's order."""
        return list(self.agent.links)

    def heard(self, sender):
        """The last step of which a valid message came from ``sender`` (None: none yet)."""
        return self.protocol.heard.get(sender)

    def estimate_finite(self):
        """Whether the robot's current mean and covariance are finite."""
        mu, cov = self.agent.moments(copy=False)
        return bool(np.isfinite(mu).all() and np.isfinite(cov).all())

    # -- counters (read-only views) ---------------------------------------------------------
    @property
    def links(self):
        """Per-link counters (:data:`~.counters.LINK_COUNTERS`, with the engine's ``sent``, ``fused``
        and rejections: :meth:`~.counters.Counters.snapshot`), as of the call (a copy)."""
        return self.counters.snapshot(self.agent)["links_runtime"]

    @property
    def meas_counts(self):
        """Measurement outcomes by reason (with the engine's ``gated``; a reason never seen is 0)."""
        return defaultdict(int, self.counters.snapshot(self.agent)["measurements"])

    # -- measurements -------------------------------------------------------------------------
    def measurement(self, sensor, variables, landmark, value, covariance):
        """An engine measurement from message fields (see :meth:`MeasurementIntake.measurement`)."""
        return self.intake.measurement(sensor, variables, landmark, value, covariance)

    def on_measurement(self, rec, now=None):
        """Queue measurement ``rec`` (a :class:`~.records.MeasurementRecord`, as received) for the
        step that contains its stamp; returns a status string (``"queued"``, ``"stale"`` or
        ``"rejected: <reason>: ..."``).

        ``now`` (the clock) rejects stamps too far in the future (see :mod:`.intake`)."""
        return self.intake.offer(rec.stamp, rec.source, rec.seq, rec.sensor, rec.variables, rec.landmark,
                                 rec.value, rec.cov, self.agent.step, now)

    def queue_measurement(self, stamp, source, seq, m):
        """Queue an already built engine measurement (replay)."""
        self.intake.queue(stamp, source, seq, m)

    # -- control inputs -----------------------------------------------------------------------
    @property
    def controlled(self):
        """The robot's variables that take a control input: name -> (Variable, control dim, form)
        (:class:`~.controls.ControlIntake`; empty for a robot of the linear scenarios)."""
        return self.controls.controlled

    def on_control(self, rec, now=None):
        """Queue control sample ``rec`` (a :class:`~.controls.ControlRecord`: odometry, a velocity
        command, a target's known velocity) for the step that contains its stamp; returns
        ``"queued"``, ``"stale"`` or ``"rejected: <reason>: ..."`` (counted under the reason)."""
        return self.controls.offer(rec, self.agent.step, now)

    def preset_controls(self, k, controls, gaps=()):
        """Predict step ``k`` with ``controls`` (``{Variable: Control}``) as they are (replay of a
        recorded step; ``gaps``: those that were the gap fallback)."""
        self.controls.preset(k, controls, gaps)

    # -- ticks ----------------------------------------------------------------------------------
    def _new_record(self, k):
        return EstimateRecord(robot=self.robot, step=k, stamp=self.clock.step_time(k), rule=self.agent.rule.name,
                              variables=tuple(self.agent.scope.names), dims=tuple(v.dim for v in self.agent.scope))

    def _fill_record(self):
        """Copy the current estimate into the current step's record (when the step is finished)."""
        self.record.mean, self.record.cov = self.agent.moments()
        self.record.deflation = self.agent.lam
        self._apply_undone()

    def _apply_undone(self):
        """Fusions the engine undid when it settled the step (:meth:`Agent.settle`: neither the
        replay nor the union rule gave a valid joint) no longer count as fused: counted
        ``undone`` (and as a rejection, in the engine's store) and left out of the step's record
        if it is not published yet."""
        for nb, step in self.agent.take_undone():
            self.counters.link(nb, "undone")   # (the engine's link no longer counts it fused)
            rec = self.record
            if rec.step == step and nb in [s for s, _ in rec.fused]:
                keep = [i for i, (s, _) in enumerate(rec.fused) if s != nb]
                rec.fused = [rec.fused[i] for i in keep]
                rec.fused_omegas = [rec.fused_omegas[i] for i in keep]

    def _finish(self, rec):
        self._fill_record()
        self.finished.append(rec)

    def _finish_current(self):
        if not self.closed:
            self._finish(self.record)
        self.closed = False

    def close_window(self):
        """Finish the current step's record before the next step starts, once nothing can change
        it (with ``sensor_min_period`` > 0; returns whether it did): a valid message of the step came
        from every neighbour (:meth:`~.protocol.MessageProtocol.heard_all`) and every own message
        of the step was acked, so no fusion and no ack is left for it. The fused estimate then
        goes out without waiting for the next step."""
        if self.settings.sensor_min_period <= 0.0 or self.closed or self.record.processed is None:   # the prior
            return False
        k = self.agent.step
        if self.agent.rule.communicates:
            if not self.protocol.heard_all(k):
                return False
            for link in self.agent.links.values():
                if link.outbox is None or link.outbox.step != k or not link.confirmed:
                    return False
        self._finish(self.record)
        self.closed = True
        return True

    def _record_confirmed(self, recipient, seq, delivered):
        self.record.confirmed.append((recipient, seq, bool(delivered)))

    def _record_fused(self, sender, seq, omega):
        self.record.fused.append((sender, seq))
        self.record.fused_omegas.append(omega)

    def start_at(self, step):
        """Move the start step (the prior's step) to ``step``, before any step is processed.

        A node joining a running team picks the grid step due when it starts; if its set-up
        (ROS registrations on a loaded machine) took longer than a step, it starts from the step
        due when its loop begins instead of catching up steps without fusion. Queued measurements
        of ``step`` and earlier are dropped and counted ``stale`` (the prior holds none of them).
        Raises :class:`~fgddf_ros.engine.errors.PhaseError` once anything was processed or fused
        (see :meth:`~fgddf_ros.engine.agent.Agent.start_at`).
        """
        self.agent.start_at(step)
        self.settings = replace(self.settings, start_step=self.agent.step)
        self.intake.start_step = self.controls.start_step = self.agent.step
        self.record = self._new_record(self.agent.step)
        self._fill_record()
        old = self.intake.take(self.agent.step)
        if old:
            self.counters.measurement("stale", len(old))
        self.controls.drop_through(self.agent.step)
        return len(old)

    def ready(self, now):
        """Whether the next step :math:`k` may be processed at ``now``, before its time
        :math:`t_k +` latency, with the result of processing it then: ``sensor_min_period`` > 0,
        :math:`t_k` has come, every sensor's measurement set of step :math:`k` is final
        (:meth:`~.intake.MeasurementIntake.complete`) and a valid step-:math:`(k-1)` message of
        every neighbour is in (:meth:`~.protocol.MessageProtocol.heard_all`), so the fusion window
        of step :math:`k-1` has nothing left to wait for."""
        if self.settings.sensor_min_period <= 0.0:
            return False
        k = self.agent.step + 1
        if now + TIME_EPS < self.clock.step_time(k):
            return False
        if self.agent.rule.communicates and not self.protocol.heard_all(self.agent.step):
            return False
        return self.intake.complete(k, self.settings.sensor_min_period) and self.controls.complete(k)

    def caught_up(self, now, idle_before=None):
        """After a stall: whether the measurements of every step due at ``now`` are in, by
        :meth:`~.intake.MeasurementIntake.caught_up` with the early window (dt when it is 0);
        sensors silent since the wall time ``idle_before`` are not waited for."""
        window = self.settings.sensor_min_period or self.clock.dt
        return self.intake.caught_up(self.clock.due_step(now), window, self.agent.step, idle_before)

    def tick(self, now):
        """Process every step that is due at ``now``, or the next one if it is :meth:`ready`.

        Returns ``(outgoing, acks)``: the fusion messages to publish for the new step
        and the acks of buffered messages fused now. Finished steps are collected for
        publishing (:meth:`take_finished`).
        """
        due = self.clock.due_step(now)
        if due <= self.agent.step:
            if not self.ready(now):
                return [], []
            due = self.agent.step + 1
            self.early_steps += 1
        self._finish_current()
        while self.agent.step < due:
            k = self.agent.step + 1
            ctl = self.controls.take(k)
            self.agent.predict(controls=ctl or None)
            use = self.intake.take(k)
            rec = self._new_record(k)
            rec.processed = now
            if ctl:
                gaps = self.controls.gaps
                rec.controls = [(v.name, c.value, c.cov, v.name in gaps) for v, c in ctl.items()]
                if gaps:   # a shared variable predicted on the fallback: its links' common parts differ
                    forget_gapped_links(self.agent, gaps)
            if use and self.nis:   # gross errors (motion-capture glitches) left out, counted per sensor
                kept = self.agent.gate_measurements([p[3] for p in use], self.nis)
                if len(kept) < len(use):
                    ids = set(map(id, kept))
                    use = [p for p in use if id(p[3]) in ids]
            if use:
                try:
                    self.agent.update([p[3] for p in use])
                    rec.measurements = [(p[1], p[2]) for p in use]
                except FgddfError as e:   # e.g. a range-bearing singularity: drop the batch, count it
                    self.counters.measurement("rejected:" + e.reason, len(use))
            self.record = rec
            if k < due:                  # a skipped step: no fusion phase
                self.counters.steps_without_fusion += 1
                self._finish(rec)
        loc = self._new_record(due)   # the due step before any fusion: published at once
        loc.processed = now
        loc.mean, loc.cov = self.agent.moments()
        loc.deflation, loc.measurements, loc.phase = self.agent.lam, list(self.record.measurements), "local"
        loc.controls = list(self.record.controls)
        self.local.append(loc)
        outgoing = []
        if self.agent.rule.communicates:
            for nb in self.agent.links:
                msg = self.agent.outgoing(nb, stamp=self.clock.step_time(due))
                outgoing.append(msg)
                self.record.sent.append((nb, msg.seq))
        acks = self.protocol.buffered_due(due, now)
        self._apply_undone()
        self.close_window()   # a robot without neighbours: nothing to wait for
        return outgoing, acks

    def take_local(self):
        """The records of phase ``local`` made since the last call (oldest first); clears the list."""
        out, self.local = self.local, []
        return out

    def take_finished(self):
        """The finished step records to publish (oldest first); clears the list."""
        out, self.finished = self.finished, []
        return out

    def flush(self):
        """Finish the current step (at shutdown): its estimate goes to the finished records."""
        self._finish_current()

    # -- fusion messages ----------------------------------------------------------------------
    def on_fusion_message(self, msg, now, authenticated=True):
        """Handle a received engine :class:`FusionMessage`; returns the :class:`Ack` or None.

        ``authenticated``: the caller's verdict on the sender (team-key HMAC, publisher id)."""
        ack = self.protocol.received(msg, now, authenticated)
        self._apply_undone()
        self.close_window()
        return ack

    def on_unauthenticated(self, sender):
        """Count a fusion message whose sender failed authentication (never acked)."""
        self.protocol.unauthenticated(sender)

    def on_undecodable(self, sender, recipient, step, seq, reason, now):
        """Count a fusion message that could not even be decoded; returns its negative Ack."""
        return self.protocol.undecodable(sender, recipient, step, seq, reason, now)

    def on_ack(self, ack, now, authenticated=True):
        """Handle an ack of one of this robot's messages; returns a status string."""
        status = self.protocol.ack_received(ack, now, authenticated)
        if status == "confirmed":
            self.close_window()
        return status

    # -- reading ----------------------------------------------------------------------------------
    def diagnostics(self):
        """Counters, lambda and omega as a plain dict."""
        d = self.agent.diagnostics()
        d.update(self.counters.snapshot(self.agent))
        d["early_steps"] = self.early_steps
        d["controls"] = dict(self.controls.counts)
        d["communicates"] = self.agent.rule.communicates
        return d
