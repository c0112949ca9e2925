"""The declarative records of a scenario (frozen dataclasses): one record per concept, and
every default written once, here. :mod:`fgddf_ros.scenario.loader` validates YAML into them;
:mod:`fgddf_ros.scenario.chain` writes the defaults it does not change from them.
"""
from dataclasses import dataclass, field
from typing import Mapping, Optional, Tuple

import numpy as np

from ..engine.errors import InputError


@dataclass(frozen=True)
class DynamicsType:
    """What a dynamics type implies for its variables.

    Attributes
    ----------
    name : str
    dim : int or None
        State dimension (None: set by the variable, ``static`` only).
    position : tuple of int or None
        Position components (RMSE, range-bearing, motion capture); None: all components
        of a static bias, target or landmark.
    angles : tuple of int
        Components that are angles (wrapped to [-pi, pi)).
    """

    name: str
    dim: Optional[int]
    position: Optional[Tuple[int, ...]]
    angles: Tuple[int, ...] = ()


DYNAMICS_TYPES = {d.name: d for d in (
    DynamicsType("static", None, None),
    DynamicsType("constant_velocity", 4, (0, 2)),
    DynamicsType("controlled_position", 2, (0, 1)),
    DynamicsType("bicycle", 3, (0, 1), (2,)),
    DynamicsType("unicycle", 3, (0, 1), (2,)),
)}

SENSOR_TYPES = ("biased_position", "bias", "range_bearing_landmarks", "range_bearing_target")


@dataclass(frozen=True, eq=False)
class VariableSpec:
    """Everything the scenario says about one variable.

    Attributes
    ----------
    variable : Variable
        Name, dimension and kind (the engine's key).
    dynamics_type : str
        A key of :data:`DYNAMICS_TYPES`.
    dynamics : Dynamics
        The engine model built from it.
    position : tuple of int or None
        Position components, None for a pose-less variable without positions.
    prior_mean, prior_cov : ndarray
        The independent Gaussian prior.
    truth : ndarray or None
        The true initial value used to synthesize data (None: simulated).
    """

    variable: object
    dynamics_type: str
    dynamics: object
    position: Optional[Tuple[int, ...]]
    prior_mean: np.ndarray
    prior_cov: np.ndarray
    truth: Optional[np.ndarray] = None

    @property
    def error_components(self):
        """Components compared with the truth: the position, or all of them."""
        return tuple(self.position) if self.position is not None else tuple(range(self.variable.dim))


@dataclass(frozen=True)
class ScenarioHead:
    """``scenario:``: name, filter period [s], run length [steps]."""

    name: str
    dt: float
    steps: int = 200
    description: str = ""


class ProbabilityError(InputError):
    """A probability outside [0, 1]; :attr:`name` is the variable (a key path, a parameter or an
    option), :attr:`detail` says why."""

    reason = "invalid_probability"

    def __init__(self, name, value):
        self.name, self.value = name, value
        self.detail = "%r is outside [0, 1]" % (value,)
        super().__init__("%s: %s" % (name, self.detail))


def probability(value, name):
    """``value`` as a float when it is a number in [0, 1] (a success probability); the one check
    of that range, for the scenario, the node's settings and the programs' options.

    Raises
    ------
    ProbabilityError
        Naming ``name``, when ``value`` is not a number in [0, 1] (NaN included).
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value <= 1.0:
        raise ProbabilityError(name, value)
    return float(value)


@dataclass(frozen=True)
class NetworkSettings:
    """``network:``: undirected links and the message success probability."""

    links: Tuple[Tuple[str, str], ...] = ()
    success_prob: float = 1.0


@dataclass(frozen=True)
class FusionSettings:
    """``fusion:``: rule, conservative-filtering scheme, the CI-type rules' criterion and HS-CF's
    fallback on a link whose common part is unknown (``ici`` or ``ci``) and when its messages
    resend the sender's marginal after a one-sided exchange (``cf_resend``: ``fusing_end``,
    ``both_ends`` or ``none``)."""

    rule: str = "hs_cf"
    conservative: str = "conditional"
    ci_criterion: str = "logdet"
    cf_fallback: str = "ici"
    cf_resend: str = "fusing_end"


@dataclass(frozen=True)
class FilterSettings:
    """``filter:``: iterated-EKF relinearizations of nonlinear updates."""

    max_iterations: int = 1
    tolerance: float = 1e-3

    def options(self):
        """Keyword options of :class:`~fgddf_ros.engine.InformationFilter`."""
        return {"max_iterations": self.max_iterations, "tolerance": self.tolerance}


@dataclass(frozen=True)
class TargetMotion:
    """``truth.targets:``: how simulated targets move.

    ``motion: model`` draws from each target's own dynamics (controlled position: a known
    displacement of ``speed`` per second along a heading that random-walks with
    ``turn_rate_std`` per step); ``straight_then_turn`` is the hardware experiment's: straight
    at ``speed`` for ``straight_time``, then a right turn of a random angle
    (``turn_angle_mean_deg`` +- ``turn_angle_std_deg``) over ``turn_time``, starting uniformly
    in a square of side ``area``.
    """

    motion: str = "model"
    speed: float = 0.5
    straight_time: float = 4.0
    turn_time: float = 0.5
    turn_angle_mean_deg: float = 90.0
    turn_angle_std_deg: float = 25.0
    area: float = 10.0
    turn_rate_std: float = 0.05


@dataclass(frozen=True)
class RobotMotion:
    """``truth.robots:``: simulated robots drive at ``speed`` [m/s]; a bicycle with a sinusoidal
    steering angle of ``steer_amplitude`` [rad], a unicycle with a sinusoidal yaw rate of
    ``turn_rate_amplitude`` [rad/s], both of period ``steer_period`` [s].

    ``odometry_std`` = ``[sigma_v, sigma_omega]`` [m/s, rad/s]: standard deviations of the
    zero-mean Gaussian noise on the body velocities the mocap simulator publishes as each
    robot's wheel odometry (:mod:`fgddf_ros.sim.odometry`); ``[0, 0]`` (default) is exact
    odometry. It never moves the truth, which follows the exact control."""

    speed: float = 1.0
    steer_amplitude: float = 0.1
    steer_period: float = 20.0
    turn_rate_amplitude: float = 0.2
    odometry_std: Tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class MeasurementOutliers:
    """``truth.outliers:``: gross errors of simulated linear measurements (motion-capture
    glitches): with probability ``prob`` a measurement jumps by ``jump_min``..``jump_max`` [m] in a
    uniformly random direction (drawn from a stream of its own, so the other draws of a seed
    are unchanged)."""

    prob: float = 0.0
    jump_min: float = 5.0
    jump_max: float = 10.0


#: topic prefix of the mocap simulator's clean truth, ``/mocap_truth/<body>/pose`` (published only
#: while it injects :class:`MocapOutliers`; evaluation then prefers it to the motion-capture topics)
TRUTH_PREFIX = "/mocap_truth"


@dataclass(frozen=True)
class MocapOutliers:
    """``truth.mocap_outliers:``: the motion-capture simulator's marker confusions. While a
    target is within ``radius`` [m] of a robot body, each of its published poses is, with
    probability ``prob``, the robot's position instead (the system takes the robot's markers for
    the target's, as in the paper's hardware runs). ``radius`` 0 (default) turns them off. The
    simulator also publishes the clean truth (docs/ros.md, "Motion-capture outliers").
    ``start`` and ``duration`` [s after step 0] limit the confusions to a window (``duration`` 0:
    no end); ``bodies`` to some target bodies (empty: all). With ``topic_prefix`` set the confused
    poses go to that prefix only and the scenario's prefix stays clean, so that one robot's Vicon
    node (``vicon_prefix:=``) sees them and the others do not."""

    radius: float = 0.0
    prob: float = 1.0
    start: float = 0.0
    duration: float = 0.0
    bodies: Tuple[str, ...] = ()
    topic_prefix: str = ""


@dataclass(frozen=True)
class TruthSettings:
    """``truth:``: target and robot motion of simulated runs, and measurement outliers."""

    targets: TargetMotion = field(default_factory=TargetMotion)
    robots: RobotMotion = field(default_factory=RobotMotion)
    outliers: MeasurementOutliers = field(default_factory=MeasurementOutliers)
    mocap_outliers: MocapOutliers = field(default_factory=MocapOutliers)


@dataclass(frozen=True)
class ViconSettings:
    """``vicon:``: motion-capture topics ``<topic_prefix>/<body>/pose`` and the body of each
    variable (default: its own name)."""

    topic_prefix: str = "/vrpn_client_node"
    frame_id: str = "world"
    bodies: Mapping[object, str] = field(default_factory=dict)
    rate: Optional[float] = None


@dataclass(frozen=True)
class IntegritySettings:
    """``integrity:``: what a robot accepts from the network (bounds checked before any state
    change; a violation is a counted rejection with its reason).

    Attributes
    ----------
    information_max : float
        Largest :math:`|\\zeta_i|`, :math:`|\\Lambda_{ij}|` of a fusion message (1e12: sigma of 1 um).
    mean_max : float
        Largest :math:`|\\mu_i|` of a robot's estimate after fusing a message [m, rad].
    r_min, r_max : float
        Eigenvalue range of a measurement's noise covariance R [m^2] (R = 1e-320 I would make
        R^-1 overflow).
    value_max : float
        Largest :math:`|z_i|` of a measurement or a motion-capture position [m].
    future_steps : int
        Fusion messages at most this many steps ahead are buffered; further ones are rejected.
    stamp_future : float
        Measurements and poses stamped more than this [s] ahead of the clock are rejected.
    max_pending : int
        Measurements queued at most (per robot).
    consistency : float or None
        Confidence of the track-to-track chi-square test of every fusion message against the
        robot's own estimate of the common variables (``inconsistent``); None or 0 turns it off.
    nis : float or None
        Confidence of the NIS gate of each (linear) measurement against the predicted estimate
        in the fusion node (``gated``, counted per sensor); None or 0 turns it off.
    ceiling_margin : float or None
        A fusion message whose marginal information on a variable exceeds the team's information
        ceiling (docs/theory.md §12.1) by more than this factor is rejected ``over_ceiling``;
        None or 0 turns the check off.
    ceiling_rate : float
        Measurements per sensor and step the ceiling allows for (the Vicon node's ``~sensor_min_period``
        of 0.5 dt lets 2 through).
    ceiling_min_range : float
        Smallest range [m] of a range-bearing measurement the ceiling allows for.
    consistency_window : int
        The last this many messages of a link are tested together (``inconsistent_window``);
        0 turns the window test off.
    trust_failures, trust_window : int
        ``trust_failures`` rejections ``over_ceiling``, ``inconsistent`` or ``inconsistent_window``
        of a neighbour within ``trust_window`` steps quarantine it.
    quarantine_time : float
        Seconds a quarantined neighbour's messages are rejected (``quarantined``); it then rejoins
        by covariance intersection.
    lockin_window, lockin_gated : int
        Lock-in: a variable of which most of the robot's own measurements were gated in
        ``lockin_gated`` of the last ``lockin_window`` steps that measured it is re-initialised
        from its prior and re-acquired from the robot's own data (0 turns it off).
    recovery_time : float
        Seconds after a re-initialisation in which no neighbour's message on the variable is fused.
    """

    information_max: float = 1e12
    mean_max: float = 1e5
    r_min: float = 1e-10
    r_max: float = 1e10
    value_max: float = 1e5
    future_steps: int = 5
    stamp_future: float = 1.0
    max_pending: int = 10000
    consistency: Optional[float] = 0.999999
    nis: Optional[float] = 0.999999
    ceiling_margin: Optional[float] = 1.5
    ceiling_rate: float = 2.0
    ceiling_min_range: float = 0.5
    consistency_window: int = 10
    trust_failures: int = 3
    trust_window: int = 10
    quarantine_time: float = 5.0
    lockin_window: int = 10
    lockin_gated: int = 5
    recovery_time: float = 2.0
