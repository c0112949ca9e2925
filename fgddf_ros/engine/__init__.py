"""Pure numpy/scipy engine for heterogeneous factor-graph decentralized data fusion.

Imports neither rospy nor any message type; simulation, replay and the ROS nodes
all drive :class:`~fgddf_ros.engine.agent.Agent`.
"""
from .agent import REJECT_REASONS, Agent, MessageGates, centralized
from .conservative import SCHEMES, make_scheme
from .errors import (DuplicateVariableError, FgddfError, InputError, MessageError, ModelError,
                     NonFiniteError, NotPositiveDefiniteError, NotSymmetricError, PhaseError,
                     ShapeError, UnknownVariableError)
from .fusion import RULES, FusionMessage, ci_weight, make_rule, message_floats
from .gaussian import InfoGaussian, product_of
from .information_filter import Control, InformationFilter
from .models import (Bicycle, LinearDynamics, LinearMeasurement, Measurement, RangeBearing, Static, Unicycle,
                     constant_velocity, controlled_position, wrap_angle)
from .variables import Key, Kind, Scope, Variable

__all__ = [
    "Agent", "MessageGates", "centralized", "REJECT_REASONS", "SCHEMES", "make_scheme", "RULES", "make_rule",
    "FusionMessage", "ci_weight", "message_floats", "InfoGaussian", "product_of",
    "InformationFilter", "Control", "Bicycle", "LinearDynamics", "LinearMeasurement", "Measurement",
    "RangeBearing", "Static", "Unicycle", "constant_velocity", "controlled_position", "wrap_angle",
    "Key", "Kind", "Scope", "Variable", "FgddfError", "InputError", "MessageError", "ModelError",
    "NonFiniteError", "NotPositiveDefiniteError", "NotSymmetricError", "PhaseError", "ShapeError",
    "UnknownVariableError", "DuplicateVariableError",
]
