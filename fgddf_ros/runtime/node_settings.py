"""The settings of one run of a robot's fusion node: a typed, frozen record.

:class:`NodeSettings` is what a fusion node runs with, what it publishes on its latched
``settings`` topic (:meth:`NodeSettings.to_dict`), what a bag holds of it
(:meth:`NodeSettings.from_message`) and what :class:`~fgddf_ros.runtime.robot.RobotRuntime`
takes. Every default is written once, on the fields (or, for those relative to the step or
to the scenario, in :meth:`NodeSettings.for_robot` and ``__post_init__``), and every value is
validated once, when a record is made; a bad value raises :class:`SettingsError` naming the
field. The ROS layer reads the fields marked as parameters from the node's private parameters
(:func:`fgddf_ros.ros.params.node_settings`); nothing here imports rospy.

What a team must share, and the digest of its scenario, are compared on the published
message (:mod:`.settings`); the message also carries the scenario's YAML and the message
definitions' md5 sums, which are not settings of the node and so not fields here.
"""
from dataclasses import MISSING, asdict, dataclass, field, fields
from typing import Optional, Tuple

from ..engine.conservative import SCHEMES
from ..engine.errors import InputError
from ..engine.fusion import CI_CRITERIA, INTERSECTIONS, RESEND, RULES
from ..scenario.spec import ProbabilityError, probability
from ..scenario.yaml_nodes import range_problem

#: the default ``latency``, as a share of dt
LATENCY_SHARE = 0.3
#: the default ``sensor_min_period`` (and the Vicon node's rate limit), as a share of dt
SENSOR_MIN_PERIOD_SHARE = 0.5
#: the largest ``clock_offset`` [s] a node emulates
MAX_CLOCK_OFFSET = 10.0

#: keys of a settings message older nodes did not publish, with the value such a bag stands
#: for where it is not the field's default (:meth:`NodeSettings.from_message`; the other
#: missing keys get the field's default)
OLD_BAG_VALUES = {
    "cf_fallback": "ci",        # nodes before the setting (fusion.cf_fallback) fell back to CI
    "cf_resend": "none",        # nodes before the setting (fusion.cf_resend) resent nothing
    "ci_criterion": None,       # not recorded: the scenario's
    "sensor_min_period": 0.0,   # nodes before the setting processed every step at its time
}


class SettingsError(InputError):
    """A node setting is invalid or missing; :attr:`field` names it, :attr:`detail` says why."""

    reason = "invalid_setting"

    def __init__(self, field_name, detail):
        self.field = field_name
        self.detail = detail
        super().__init__("%s: %s" % (field_name, detail))


def _parameter(default):
    """A field that the fusion node reads from its private parameter ``~<field name>``."""
    return field(default=default, metadata={"parameter": True})


def _run(default):
    """A field that the node sets itself when it starts (not a parameter)."""
    return field(default=default, metadata={"parameter": False})


@dataclass(frozen=True)
class NodeSettings:
    """The settings of one run of a robot's fusion node.

    Attributes
    ----------
    robot : str
        The robot's name in the scenario (``~robot``).
    scenario_name : str
        The scenario's ``name``.
    dt : float
        The scenario's step [s] (> 0).
    neighbours : tuple of str
        The robot's neighbours in the scenario (its links, in the agent's order).
    rule, conservative : str
        Fusion rule (:data:`~fgddf_ros.engine.fusion.RULES`) and conservative-filtering scheme
        (:data:`~fgddf_ros.engine.conservative.SCHEMES`); parameters ``~rule``, ``~conservative``
        (default: the scenario's ``fusion.rule``, ``fusion.conservative``).
    cf_fallback : str
        HS-CF's intersection on a link whose common part is unknown
        (:data:`~fgddf_ros.engine.fusion.INTERSECTIONS`; the scenario's ``fusion.cf_fallback``).
    cf_resend : str
        Where HS-CF fuses a one-sided exchange by the union rule with a resent marginal
        (:data:`~fgddf_ros.engine.fusion.RESEND`; the scenario's ``fusion.cf_resend``; older bags:
        ``none``, as those nodes did).
    ci_criterion : str or None
        The CI-type rules' criterion (:data:`~fgddf_ros.engine.fusion.CI_CRITERIA`; the
        scenario's ``fusion.ci_criterion``); None: not recorded (older bags), the scenario's.
    success_prob : float
        Probability that a received fusion message is kept, in [0, 1] (``~success_prob``;
        default: the scenario's ``network.success_prob``).
    seed : int
        Seeds the per-link drop draws (``~seed``, >= 0; default 0).
    start_time : float
        ROS time [s] of step 0, the team's grid (``~start_time``, >= 0; default 0).
    latency : float
        A step is processed at the latest this long [s] after its time (``~latency``, in
        [0, dt]; default :data:`LATENCY_SHARE` dt).
    late_margin : float
        Fusion messages of step k are fused until :math:`t_{k+1} +` latency less this
        (``~late_margin``, in [0, dt]; default 0).
    sensor_min_period : float
        A step is processed early once every sensor delivered a measurement stamped within this
        [s] of its time (``~sensor_min_period``, in [0, dt]; default
        :data:`SENSOR_MIN_PERIOD_SHARE` dt; 0: never early). At most the producer's rate limit
        (the Vicon node's ``~sensor_min_period``).
    clock_offset : float
        Added to every ROS time the node reads (``~clock_offset``, in
        [-:data:`MAX_CLOCK_OFFSET`, :data:`MAX_CLOCK_OFFSET`] s; default 0).
    check_publisher : bool
        Accept robot R's messages only from ``publisher_pattern`` (``~check_publisher``;
        default True).
    publisher_pattern : str
        The publisher (caller id) of robot R's messages, ``{robot}`` standing for R
        (``~publisher_pattern``; default ``/{robot}/fusion``).
    team_key : bool
        Whether fusion messages and acks are signed (a ``~team_key_file`` is set; default False).
    start_step : int
        The grid step the run starts from (its prior; >= 0; default 0).
    incarnation : int
        Random id of the run, carried by its fusion messages (>= 0; 0 offline).
    """

    robot: str
    scenario_name: str
    dt: float
    neighbours: Tuple[str, ...]
    rule: str
    conservative: str
    cf_fallback: str
    success_prob: float
    ci_criterion: Optional[str] = None
    cf_resend: str = "fusing_end"
    seed: int = _parameter(0)
    start_time: float = _parameter(0.0)
    latency: Optional[float] = _parameter(None)
    late_margin: float = _parameter(0.0)
    sensor_min_period: Optional[float] = _parameter(None)
    clock_offset: float = _parameter(0.0)
    check_publisher: bool = _parameter(True)
    publisher_pattern: str = _parameter("/{robot}/fusion")
    team_key: bool = _run(False)
    start_step: int = _run(0)
    incarnation: int = _run(0)

    def __post_init__(self):
        def put(name, value):
            object.__setattr__(self, name, value)
        put("robot", _string("robot", self.robot, nonempty=True))
        put("scenario_name", _string("scenario_name", self.scenario_name))
        put("dt", _number("dt", self.dt, low=0.0, low_open=True))
        dt = self.dt
        if isinstance(self.neighbours, (str, bytes)) or not isinstance(self.neighbours, (list, tuple)):
            raise SettingsError("neighbours", "expected a list of robot names, got %r" % (self.neighbours,))
        put("neighbours", tuple(_string("neighbours", n, nonempty=True) for n in self.neighbours))
        put("rule", _choice("rule", self.rule, RULES))
        put("conservative", _choice("conservative", self.conservative, SCHEMES))
        put("cf_fallback", _choice("cf_fallback", self.cf_fallback, INTERSECTIONS))
        put("cf_resend", _choice("cf_resend", self.cf_resend, RESEND))
        if self.ci_criterion is not None:
            put("ci_criterion", _choice("ci_criterion", self.ci_criterion, CI_CRITERIA))
        value = _number("success_prob", self.success_prob)
        try:
            put("success_prob", probability(value, "success_prob"))
        except ProbabilityError as e:
            raise SettingsError("success_prob", e.detail)
        put("seed", _integer("seed", self.seed))
        put("start_time", _number("start_time", self.start_time, low=0.0))
        put("latency", LATENCY_SHARE * dt if self.latency is None
            else _number("latency", self.latency, low=0.0, high=dt))
        put("late_margin", _number("late_margin", self.late_margin, low=0.0, high=dt))
        put("sensor_min_period", SENSOR_MIN_PERIOD_SHARE * dt if self.sensor_min_period is None
            else _number("sensor_min_period", self.sensor_min_period, low=0.0, high=dt))
        put("clock_offset", _number("clock_offset", self.clock_offset, low=-MAX_CLOCK_OFFSET,
                                    high=MAX_CLOCK_OFFSET))
        put("check_publisher", _boolean("check_publisher", self.check_publisher))
        put("publisher_pattern", _pattern("publisher_pattern", self.publisher_pattern))
        put("team_key", _boolean("team_key", self.team_key))
        put("start_step", _integer("start_step", self.start_step))
        put("incarnation", _integer("incarnation", self.incarnation))

    # -- loaders ------------------------------------------------------------------------------
    @classmethod
    def for_robot(cls, scenario, robot, **values):
        """The settings of ``robot`` in ``scenario``, with ``values`` for the fields given.

        ``robot``, ``scenario_name``, ``dt`` and ``neighbours`` come from the scenario; ``rule``,
        ``conservative``, ``cf_fallback``, ``cf_resend``, ``ci_criterion`` and ``success_prob`` default to the
        scenario's, every other field to its own default. A value of None is the default.

        Raises
        ------
        SettingsError
            ``robot`` is not a robot of the scenario, or a value is invalid (named).
        TypeError
            A name in ``values`` is not a field, or one that the scenario sets.
        """
        unknown = sorted(set(values) - set(GIVEN))
        if unknown:
            raise TypeError("NodeSettings.for_robot: %s %s not a setting one gives (settings: %s)"
                            % (", ".join(unknown), "is" if len(unknown) == 1 else "are", ", ".join(GIVEN)))
        if robot not in scenario.robots:
            raise SettingsError("robot", "%r is not a robot of scenario %s (robots: %s)"
                                % (robot, scenario.name, ", ".join(scenario.robots)))
        given = {k: v for k, v in values.items() if v is not None}
        fusion = scenario.fusion
        resolved = {"rule": fusion.rule, "conservative": fusion.conservative, "cf_fallback": fusion.cf_fallback,
                    "cf_resend": fusion.cf_resend,
                    "ci_criterion": fusion.ci_criterion, "success_prob": scenario.network.success_prob}
        resolved.update(given)
        return cls(robot=robot, scenario_name=scenario.name, dt=scenario.dt,
                   neighbours=tuple(scenario.neighbours(robot)), **resolved)

    @classmethod
    def from_message(cls, message):
        """The record of a published settings message (the YAML mapping of a ``settings`` topic).

        Keys older nodes did not publish get :data:`OLD_BAG_VALUES` or else the field's default
        (this is the only place that knows what an older bag lacks). Keys that are not fields
        (the scenario's YAML, the md5 sums, the fusion digest) are left out.

        Raises
        ------
        SettingsError
            The message is not a mapping, lacks a setting every node published (named), or holds
            an invalid value (named).
        """
        if not isinstance(message, dict):
            raise SettingsError("settings", "expected a mapping, got %s" % type(message).__name__)
        values = {}
        for f in fields(cls):
            if f.name in message:
                values[f.name] = message[f.name]
            elif f.name in OLD_BAG_VALUES:
                values[f.name] = OLD_BAG_VALUES[f.name]
            elif f.name in REQUIRED:
                raise SettingsError(f.name, "missing from the settings message")
        return cls(**values)

    def to_dict(self):
        """The record as plain data (``neighbours`` a list): the keys and values of the settings
        message (:meth:`from_message` reads it back)."""
        out = asdict(self)
        out["neighbours"] = list(self.neighbours)
        return out


def field_default(name):
    """The default of field ``name`` of :class:`NodeSettings` (None: relative to dt, or none)."""
    for f in fields(NodeSettings):
        if f.name == name:
            return None if f.default is MISSING else f.default
    raise KeyError(name)


#: the fields a node reads from its private parameters ``~<name>`` (those without a value default
#: to the scenario's)
PARAMETERS = ("rule", "conservative", "success_prob") + tuple(
    f.name for f in fields(NodeSettings) if f.metadata.get("parameter"))
#: the fields :meth:`NodeSettings.for_robot` takes (the others come from the scenario)
GIVEN = ("rule", "conservative", "cf_fallback", "cf_resend", "ci_criterion", "success_prob") + tuple(
    f.name for f in fields(NodeSettings) if "parameter" in f.metadata)
#: the fields a settings message must hold (every node published them)
REQUIRED = ("robot", "scenario_name", "dt", "neighbours", "rule", "conservative", "success_prob", "seed",
            "start_time")


# -- validation (each raises SettingsError naming the field) ------------------------------------
def _number(name, v, low=None, high=None, low_open=False):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise SettingsError(name, "expected a number, got %r" % (v,))
    v = float(v)
    problem = range_problem(v, low, high, low_open)
    if problem:
        raise SettingsError(name, problem)
    return v


def _integer(name, v):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or (isinstance(v, float) and not v.is_integer()):
        raise SettingsError(name, "expected an integer, got %r" % (v,))
    if v < 0:
        raise SettingsError(name, "must be >= 0, got %r" % (v,))
    return int(v)


def _boolean(name, v):
    if not isinstance(v, bool):
        raise SettingsError(name, "expected true or false, got %r" % (v,))
    return v


def _string(name, v, nonempty=False):
    if not isinstance(v, str) or (nonempty and not v):
        raise SettingsError(name, "expected a%s string, got %r" % (" non-empty" if nonempty else "", v))
    return v


def _choice(name, v, known):
    if not isinstance(v, str) or v not in known:
        raise SettingsError(name, "%r is unknown (known: %s)" % (v, ", ".join(sorted(known))))
    return v


def _pattern(name, v):
    _string(name, v, nonempty=True)
    try:
        v.format(robot="robot")
    except (KeyError, IndexError, ValueError) as e:
        raise SettingsError(name, "%r is not a pattern with {robot} only (%s: %s)" % (v, type(e).__name__, e))
    return v
