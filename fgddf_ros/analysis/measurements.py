"""Recorded measurements looked up the way an estimate refers to them: ``(source, seq)`` and time."""
import bisect

from ..runtime.clock import TIME_EPS


class MeasurementIndex:
    """One robot's recorded measurements by ``(source, seq)``, resolved by the step's time.

    A producer that restarts (the Vicon node of a rebooted robot) numbers its measurements from 1
    again, so a key can occur once per run of the producer. An estimate of step :math:`k` uses
    measurements stamped at or before :math:`t_k` (to the intake's ``TIME_EPS``; in the step, or
    queued from earlier ones after a stall), so the measurement it means is the latest one with
    that key stamped at or before :math:`t_k`.

    Parameters
    ----------
    records : iterable of MeasurementRecord
    build : callable
        ``build(record) -> engine Measurement`` (e.g. the runtime's intake, which validates it).
    """

    def __init__(self, records, build):
        self._by_key = {}
        for rec in records:
            self._by_key.setdefault(rec.key, []).append((rec.stamp, rec))
        for runs in self._by_key.values():
            runs.sort(key=lambda p: p[0])
        self._build = build
        self._built = {}

    def __len__(self):
        return sum(len(v) for v in self._by_key.values())

    def get(self, key, step_time):
        """The engine measurement ``key`` meant at a step valid at ``step_time``, or None."""
        runs = self._by_key.get(tuple(key))
        if not runs:
            return None
        i = bisect.bisect_right([s for s, _ in runs], step_time + TIME_EPS) - 1
        if i < 0:
            return None
        return self.build(runs[i][1])

    def build(self, rec):
        """The engine measurement of one recorded measurement (built once)."""
        m = self._built.get(id(rec))
        if m is None:
            m = self._built[id(rec)] = self._build(rec)
        return m
