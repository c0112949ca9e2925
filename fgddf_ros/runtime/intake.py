"""Measurement intake: message fields in, validated engine measurements queued by stamp.

A measurement names its sensor type, variables and landmark exactly as the scenario's
sensor does; its covariance R is validated (the engine's checks) and may differ from the
scenario's. Measurements wait in a queue until the step that contains their stamp is
processed (:meth:`MeasurementIntake.take`); one stamped at or before a step already
processed is ``stale``.
"""
import numpy as np

from ..engine import Measurement
from ..engine.errors import FgddfError, InputError
from ..engine.models import LinearMeasurement, RangeBearing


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
        self.models = self._model_table(scenario, robot)
        self.pending = []      # (stamp, source, seq, Measurement)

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

    def offer(self, stamp, source, seq, sensor, variables, landmark, value, covariance, processed_step):
        """Validate and queue one measurement; returns ``"queued"``, ``"stale"`` or ``"rejected: ..."``."""
        try:
            m = self.measurement(sensor, variables, landmark, value, covariance)
        except FgddfError as e:
            self.counters.measurement("rejected:" + e.reason)
            return "rejected: %s" % e
        if self.clock.in_step(stamp, processed_step):
            self.counters.measurement("stale")
            return "stale"
        self.queue(stamp, source, seq, m)
        self.counters.measurement("accepted")
        return "queued"

    def queue(self, stamp, source, seq, m):
        """Queue an already built engine measurement (replay feeds recorded ones this way)."""
        self.pending.append((float(stamp), source, int(seq), m))

    def take(self, k):
        """The queued measurements of step ``k`` and earlier, in (stamp, source, seq) order."""
        use = [p for p in self.pending if self.clock.in_step(p[0], k)]
        if use:
            self.pending = [p for p in self.pending if not self.clock.in_step(p[0], k)]
            use.sort(key=lambda p: (p[0], p[1], p[2]))
        return use

    def newest_stamp(self):
        """Stamp of the latest queued measurement, None if none is queued."""
        return max((p[0] for p in self.pending), default=None)
