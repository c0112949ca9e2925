"""A producer that restarts numbers its measurements from 1 again: an estimate's (source, seq)
means the latest measurement with that key stamped at or before the estimate's step time."""
import numpy as np

from fgddf_ros.analysis.measurements import MeasurementIndex
from fgddf_ros.runtime.records import MeasurementRecord


def _rec(stamp, seq, value):
    return MeasurementRecord(robot="robot2", stamp=stamp, source="robot2/vicon", seq=seq, sensor="bias",
                             variables=("S2",), landmark=-1, value=np.array([value, 0.0]), cov=np.eye(2))


def test_a_key_of_two_runs_of_the_producer_resolves_by_the_step_time():
    first_run = [_rec(10.0 + 0.1 * i, i + 1, float(i)) for i in range(5)]        # seq 1..5 at t = 10.0 .. 10.4
    second_run = [_rec(20.0 + 0.1 * i, i + 1, 100.0 + i) for i in range(5)]      # seq 1..5 again at t = 20.0 ..
    built = []
    idx = MeasurementIndex(second_run + first_run, lambda m: built.append(m) or m.value[0])
    assert len(idx) == 10
    key = ("robot2/vicon", 3)
    assert idx.get(key, 10.2) == 2.0            # stamped exactly at the step time: in the step
    assert idx.get(key, 15.0) == 2.0            # queued and used later (a stall), before the restart
    assert idx.get(key, 20.25) == 102.0         # after the restart: the second run's
    assert idx.get(key, 10.1) is None           # not yet sent at that step
    assert idx.get(("robot2/vicon", 9), 30.0) is None and idx.get(("other", 1), 30.0) is None
    idx.get(key, 20.3)
    assert len(built) == 2                      # each record is built (validated) once

