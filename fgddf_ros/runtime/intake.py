"""Measurement intake: message fields in, validated engine measurements queued by stamp.

A measurement names its sensor type, variables and landmark exactly as the scenario's
sensor does; its covariance R is validated (the engine's checks) and may differ from the
scenario's. Measurements wait in a queue until the step that contains their stamp is
processed (:meth:`MeasurementIntake.take`). Content is checked first (sensor, sizes,
finite values, :class:`~fgddf_ros.scenario.spec.IntegritySettings` bounds on the value and on
R's eigenvalues), then timing: a stamp at or before a step already processed is ``stale``, one
more than ``stamp_future`` ahead of the clock ``future_stamp``, and a full queue
``queue_full``. Each measurement is counted once, under one reason. Models for a non-default R
are cached per (sensor, R), at most :data:`MODEL_CACHE` of them (least recently used first out).
"""
import time
from collections import OrderedDict

import numpy as np

from ..engine import Measurement
from ..engine.errors import FgddfError, InputError
from ..engine.models import LinearMeasurement, RangeBearing
from .clock import TIME_EPS


#: models with a message-specific R kept at most (an attacker sending 10^5 distinct valid R
#: must not grow memory)
MODEL_CACHE = 64
#: measurement sources whose numbering is followed at most (for ``missing``)
MAX_SOURCES = 64
#: steps without a measurement after which a sensor is no longer waited for by :meth:`complete`
#: (a target out of the motion capture's view: 1 s at 10 Hz)
SILENT_STEPS = 10


class MeasurementRejected(InputError):
    """A measurement message was rejected; :attr:`reason` is its counter key."""

    def __init__(self, reason, detail):
        self.reason = reason
        super().__init__("%s: %s" % (reason, detail))


class MeasurementIntake:
    """The measurement queue of one robot.

    Parameters
    ----------
    scenario : Scenario
    robot : str
    clock : StepClock
    counters : Counters
    """

    def __init__(self, scenario, robot, clock, counters):
        self.robot = robot
        self.clock = clock
        self.counters = counters
        self.integrity = scenario.integrity
        self.models = self._model_table(scenario, robot)
        self.custom = OrderedDict()   # (sensor key, R bytes) -> model, LRU-bounded
        self.pending = []      # (stamp, source, seq, Measurement, sensor key or None)
        self.last_seq = {}     # source -> highest seq accepted (missing measurements)
        # complete(): (k, window, sensor keys with a measurement in the window, sensor keys expected)
        self._complete = None
        self.last_step = {}    # sensor key -> last step that took a measurement of it
        self.newest = {}       # sensor key -> newest stamp queued (caught_up)
        self.arrived = {}      # sensor key -> wall time (monotonic) of its last measurement queued
        self.start_step = 0    # the robot's start step (sensors count as heard then)

    @staticmethod
    def _model_table(sc, robot):
        table = {}
        for sensor in sc.robots[robot].sensors:
            for i, m in enumerate(sensor.models):
                lm = i if sensor.kind == "range_bearing_landmarks" else -1
                table[(sensor.kind, tuple(v.name for v in m.variables), lm)] = m
        return table

    def measurement(self, sensor, variables, landmark, value, covariance):
        """An engine :class:`Measurement` from message fields, with the message's noise R.

        Raises :class:`MeasurementRejected` (``unknown_sensor``, ``wrong_dims``) or an engine
        error (its ``reason``: ``non_finite``, ``not_symmetric``, ``not_positive_definite``).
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
            model = self.custom.get(ck)
            if model is None:
                model = self._with_noise(base, R)   # validates R: finite, symmetric, positive definite
                w = np.linalg.eigvalsh(model.R)
                g = self.integrity
                if w[0] < g.r_min or w[-1] > g.r_max:
                    raise MeasurementRejected("out_of_bounds", "R eigenvalues %.3g..%.3g outside [%g, %g]"
                                              % (w[0], w[-1], g.r_min, g.r_max))
                self.custom[ck] = model
                if len(self.custom) > MODEL_CACHE:
                    self.custom.popitem(last=False)
            else:
                self.custom.move_to_end(ck)
        m = Measurement(model, value)
        if np.abs(m.value).max() > self.integrity.value_max:
            raise MeasurementRejected("out_of_bounds", "value up to %.3g, bound %g"
                                      % (np.abs(m.value).max(), self.integrity.value_max))
        return m

    @staticmethod
    def _with_noise(base, R):
        if isinstance(base, LinearMeasurement):
            return LinearMeasurement(list(zip(base.variables, base.H_blocks)), R, name=base.name)
        if isinstance(base, RangeBearing):
            if base.target is None:
                return RangeBearing(base.pose, R, landmark=base.landmark, name=base.name)
            return RangeBearing(base.pose, R, target=base.target, target_xy=base.target_xy, name=base.name)
        raise InputError("cannot change the noise of %r" % (base,))

    def offer(self, stamp, source, seq, sensor, variables, landmark, value, covariance, processed_step, now=None):
        """Validate and queue one measurement; returns ``"queued"``, ``"stale"`` or ``"rejected: ..."``.

        ``now``: the clock, to reject stamps from the future (None: not checked)."""
        try:
            m = self.measurement(sensor, variables, landmark, value, covariance)
            stamp = float(stamp)
            if not np.isfinite(stamp):
                raise MeasurementRejected("non_finite", "stamp %r" % (stamp,))
        except FgddfError as e:
            self.counters.measurement("rejected:" + e.reason)
            return "rejected: %s" % e
        if self.clock.in_step(stamp, processed_step):
            self.counters.measurement("stale")
            return "stale"
        if now is not None and stamp > now + self.integrity.stamp_future:
            self.counters.measurement("rejected:future_stamp")
            return "rejected: future_stamp: stamp %.3f is %.3g s ahead of the clock" % (stamp, stamp - now)
        if len(self.pending) >= self.integrity.max_pending:
            self.counters.measurement("rejected:queue_full")
            return "rejected: queue_full: %d measurements queued" % len(self.pending)
        self.queue(stamp, source, seq, m, (sensor, tuple(variables), int(landmark)))
        self.counters.measurement("accepted")
        last = self.last_seq.get(source)   # producers number their measurements 1, 2, 3, ...
        if last is not None and seq > last + 1:
            self.counters.measurement("missing", seq - last - 1)
        if last is None or seq > last or seq < last - 100000:
            if last is None and len(self.last_seq) >= MAX_SOURCES:   # bounded: a flood of sources
                self.last_seq.pop(next(iter(self.last_seq)))
            self.last_seq[source] = seq
        return "queued"

    def queue(self, stamp, source, seq, m, key=None):
        """Queue an already built engine measurement (replay feeds recorded ones this way);
        ``key``: its sensor model's key (sensor, variables, landmark), for :meth:`complete`."""
        self.pending.append((float(stamp), source, int(seq), m, key))
        if key is not None:
            self.arrived[key] = time.monotonic()
            if float(stamp) > self.newest.get(key, -np.inf):
                self.newest[key] = float(stamp)
        c = self._complete
        if c is not None and key is not None and self._in_window(float(stamp), c[0], c[1]):
            c[2].add(key)

    def complete(self, k, window):
        """Whether every sensor model of the robot that is not silent has a measurement of step
        ``k`` stamped after :math:`t_k - \\text{window}` (by more than 2 TIME_EPS). Silent: no
        measurement of it in the last :data:`SILENT_STEPS` steps (counted from the start step); a
        silent sensor that resumes may lose its first measurement (counted ``stale``).

        A producer that delivers each sensor's measurements in order and at least ``window``
        apart (the Vicon node's rate limit ``~sensor_min_period``, 0.5 dt by default) sends no other
        measurement of that sensor stamped in step ``k`` after such a one, so the step's
        measurement set is final. One stamped exactly :math:`t_k - \\text{window}` does not
        count: the next one may be stamped :math:`t_k`."""
        c = self._complete
        if c is None or c[0] != k or c[1] != window:   # once per step; queue() keeps it up to date
            expected = self._heard(k)
            c = self._complete = (k, window, {p[4] for p in self.pending
                                              if p[4] is not None and self._in_window(p[0], k, window)}, expected)
        return c[3] <= c[2]

    def caught_up(self, k, window, since, idle_before=None):
        """After a stall: whether every sensor model heard in the :data:`SILENT_STEPS` steps up
        to step ``since`` (the last one processed) has queued a measurement stamped after
        :math:`t_k - \\text{window}`, so that its measurements of steps ``since + 1 .. k`` are in
        (a producer delivers each sensor's measurements in stamp order). ``idle_before``
        (monotonic wall time): a sensor whose last measurement came before it is not waited for
        (it fell silent during the stall)."""
        t = self.clock.step_time(k) - window + 2.0 * TIME_EPS
        for key in self._heard(since):
            if idle_before is not None and self.arrived.get(key, -np.inf) < idle_before:
                continue
            if not self.newest.get(key, -np.inf) > t:
                return False
        return True

    def _heard(self, k):
        """The sensor models not silent at step ``k``: one of their measurements was taken in the
        last :data:`SILENT_STEPS` steps (a model never heard counts as heard at the start step)."""
        return {key for key in self.models if self.last_step.get(key, self.start_step) >= k - SILENT_STEPS}

    def _in_window(self, stamp, k, window):
        # 2 TIME_EPS inside: a step holds stamps up to t_k + TIME_EPS, and a measurement stamped exactly
        # t_k - window (a 100 Hz mocap under a 0.5 dt rate limit) is followed by one stamped t_k
        return stamp > self.clock.step_time(k) - window + 2.0 * TIME_EPS and self.clock.in_step(stamp, k)

    def take(self, k):
        """The queued measurements of step ``k`` and earlier, in (stamp, source, seq) order."""
        use = [p for p in self.pending if self.clock.in_step(p[0], k)]
        self._complete = None
        for p in use:
            if p[4] is not None:
                self.last_step[p[4]] = k
        if use:
            self.pending = [p for p in self.pending if not self.clock.in_step(p[0], k)]
            use.sort(key=lambda p: (p[0], p[1], p[2]))
        return use
