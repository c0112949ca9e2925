"""Errors pickle whatever their constructors take (worker processes hand them back)."""
import pickle

from fgddf_ros.engine.errors import (NonFiniteError, NotPositiveDefiniteError, NotSymmetricError, ShapeError,
                                     UnknownVariableError)
from fgddf_ros.engine import MessageError
from fgddf_ros.runtime.intake import MeasurementRejected
from fgddf_ros.scenario.yaml_nodes import ScenarioError


def test_every_kind_of_error_survives_a_pickle_round_trip_with_its_message_and_attributes():
    errors = [ScenarioError("robots.robot1.sensors[0].R", "not positive definite"), ShapeError("H", (2, 4), (2, 3)),
              NonFiniteError("z"), NotSymmetricError("R", 0.5), NotPositiveDefiniteError("Lambda"),
              UnknownVariableError("T9", "robot1's scope"), MessageError("stale", "robot1 <- robot2: step 3"),
              MeasurementRejected("wrong_dims", "covariance has 3 entries")]
    for e in errors:
        f = pickle.loads(pickle.dumps(e))
        assert type(f) is type(e) and str(f) == str(e) and f.__dict__ == e.__dict__, e
        assert getattr(f, "reason", None) == getattr(e, "reason", None)
