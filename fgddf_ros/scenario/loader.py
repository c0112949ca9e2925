"""One scenario schema, validated at load, for Monte Carlo, the ROS nodes and replay.

A scenario file (YAML, see ``config/*.yaml`` for commented templates) describes the
variables (name, kind, dynamics, prior, optional true value), the robots (which
variables each estimates, its sensors), the network (links, message success
probability), the fusion settings and how the truth is simulated. Errors name the
key path: ``robots.robot2.variables[1]: unknown variable 'T9'``.
"""
import math
import os

import numpy as np
import yaml

from ..engine import (Agent, Bicycle, Unicycle, InfoGaussian, Kind, LinearMeasurement, MessageGates, RangeBearing, Static,
                     Variable, centralized, constant_velocity, controlled_position, product_of)
from ..engine.conservative import SCHEMES
from ..engine.fusion import CI_CRITERIA, INTERSECTIONS, RESEND, RULES
from .ceiling import information_ceilings, trust_settings
from .spec import (DYNAMICS_TYPES, SENSOR_TYPES, FilterSettings, FusionSettings, IntegritySettings,
                   MeasurementOutliers, MocapOutliers, NetworkSettings, ProbabilityError, RobotMotion, ScenarioHead,
                   TargetMotion, TruthSettings, VariableSpec, ViconSettings, probability)
from .yaml_nodes import Node, ScenarioError, join, matrix, vector

class Sensor:
    """A configured sensor of one robot: its measurement models and settings.

    Attributes
    ----------
    kind : str
        A key of :data:`~.spec.SENSOR_TYPES`.
    models : list of MeasurementModel
        One per landmark for ``range_bearing_landmarks``, else one.
    path : str
        Its key path in the scenario (``robots.robot1.sensors[2]``).
    max_range : float
        Sensing range [m] of a range-bearing sensor (``max_range``): a point further than this
        from the robot is not measured. ``math.inf`` (the default) sees everything.
    min_range : float
        Blind zone [m] of a range-bearing sensor (``min_range``): a point nearer than this is not
        measured (a target cannot come closer than the robot's own size; near zero range the
        bearing is meaningless and its linearization degenerate). 0 (the default) sees everything.
    """

    def __init__(self, kind, models, path, max_range=math.inf, min_range=0.0):
        self.kind = kind
        self.models = models
        self.path = path
        self.max_range = float(max_range)
        self.min_range = float(min_range)

    def __repr__(self):
        return "Sensor(%s, %d models)" % (self.kind, len(self.models))


class Robot:
    """One robot of the scenario: name, its variables (scope order), its sensors."""

    def __init__(self, name, variables, sensors, vicon_body=None):
        self.name = name
        self.variables = tuple(variables)
        self.sensors = sensors
        self.vicon_body = vicon_body

    @property
    def models(self):
        """All measurement models of the robot, in sensor order."""
        return [m for s in self.sensors for m in s.models]

    def __repr__(self):
        return "Robot(%s: %s)" % (self.name, ", ".join(v.name for v in self.variables))


class Scenario:
    """A validated scenario: the records of :mod:`fgddf_ros.scenario.spec`. Build with
    :func:`load_scenario` (every value is set there; defaults live in the records).

    Attributes
    ----------
    head : ScenarioHead
    specs : dict Variable -> VariableSpec
        In file order.
    robots : dict name -> Robot
    network : NetworkSettings
    fusion : FusionSettings
    filter : FilterSettings
    truth : TruthSettings
    vicon : ViconSettings
    integrity : IntegritySettings
    raw : dict
        The parsed YAML (recorded in bags by the ROS nodes).
    source : str or None
        Absolute path of the file, if loaded from one.
    """

    def __init__(self, head, specs, robots, network, fusion, filter_settings, truth, vicon, integrity, raw, source):
        self.head, self.specs, self.robots, self.network = head, specs, robots, network
        self.fusion, self.filter, self.truth, self.vicon = fusion, filter_settings, truth, vicon
        self.integrity = integrity
        self.raw, self.source = raw, source
        self.variables = {sp.variable.name: sp.variable for sp in specs.values()}   # name -> Variable

    # -- settings (read-only views of the records) ---------------------------------------------
    name = property(lambda self: self.head.name)
    dt = property(lambda self: self.head.dt)
    steps = property(lambda self: self.head.steps)
    links = property(lambda self: list(self.network.links))
    success_prob = property(lambda self: self.network.success_prob)
    rule = property(lambda self: self.fusion.rule)
    conservative = property(lambda self: self.fusion.conservative)
    ci_criterion = property(lambda self: self.fusion.ci_criterion)
    filter_options = property(lambda self: self.filter.options())

    def spec(self, v):
        """The :class:`VariableSpec` of variable ``v`` (a Variable or its exact name)."""
        if not isinstance(v, Variable):
            v = self.variable(v)
        return self.specs[v]

    # -- structure --------------------------------------------------------------------
    def variable(self, name):
        """The variable called exactly ``name``."""
        try:
            return self.variables[name]
        except KeyError:
            raise ScenarioError("variables", "unknown variable %r" % (name,))

    @property
    def global_variables(self):
        """Every variable estimated by some robot, in file order."""
        used = set(v for r in self.robots.values() for v in r.variables)
        return [v for v in self.variables.values() if v in used]

    @property
    def holders(self):
        """``{Variable: frozenset of robot names that estimate it}``."""
        h = {}
        for r in self.robots.values():
            for v in r.variables:
                h.setdefault(v, set()).add(r.name)
        return {v: frozenset(s) for v, s in h.items()}

    def neighbours(self, robot):
        """``{neighbour: [common variables]}`` of ``robot`` (scope order of ``robot``)."""
        out = {}
        mine = self.robots[robot].variables
        for a, b in self.links:
            if robot in (a, b):
                nb = b if a == robot else a
                theirs = set(self.robots[nb].variables)
                out[nb] = [v for v in mine if v in theirs]
        return out

    def prior(self, variables):
        """The product of the variables' (independent) priors, in the given order."""
        return product_of([InfoGaussian.from_moments([v], self.specs[v].prior_mean, self.specs[v].prior_cov)
                           for v in variables])

    def make_agent(self, robot, rule=None, conservative=None, ci_criterion=None, cf_fallback=None, consistency=True,
                   incarnation=0, start_step=0, trust=True, cf_resend=None):
        """The :class:`~fgddf_ros.engine.Agent` of ``robot`` with this scenario's settings.

        ``consistency``: True for the scenario's track-to-track message gate
        (``integrity.consistency``, what the fusion nodes run), None for none, or a confidence.
        ``trust``: True for the trust checks the fusion nodes run (information ceiling, window
        test, quarantine, lock-in recovery: :mod:`fgddf_ros.engine.trust`, from ``integrity:``),
        None or False for none. ``incarnation``, ``start_step``: see :class:`~fgddf_ros.engine.Agent`.
        ``cf_fallback``, ``cf_resend``: HS-CF's options (default: the scenario's ``fusion:``).
        """
        if robot not in self.robots:
            raise ScenarioError("robots", "unknown robot %r (known: %s)" % (robot, ", ".join(self.robots)))
        r = self.robots[robot]
        rule = rule or self.rule
        if rule != self.rule:   # a rule given at run time (command line, node parameter) is checked too
            check_topology(self.robots, self.links, rule)
        if rule in ("hs_ci", "hs_ici"):
            opts = {"criterion": ci_criterion or self.ci_criterion}
        else:
            opts = {"fallback": cf_fallback or self.fusion.cf_fallback,
                    "resend": cf_resend or self.fusion.cf_resend} if rule == "hs_cf" else {}
        return Agent(robot, self.prior(r.variables), {v: self.specs[v].dynamics for v in r.variables},
                     self.neighbours(robot), rule=rule, conservative=conservative or self.conservative,
                     holders=self.holders, rule_options=opts, filter_options=self.filter_options,
                     gates=MessageGates(self.integrity.information_max, self.integrity.mean_max,
                                        self.integrity.consistency if consistency is True else consistency),
                     incarnation=incarnation, start_step=start_step,
                     trust=trust_settings(self) if trust else None,
                     ceilings=self.ceilings([v for c in self.neighbours(robot).values() for v in c])
                     if trust and self.integrity.ceiling_margin else None)

    def ceilings(self, variables):
        """The team's information ceilings of ``variables`` (:mod:`.ceiling`), computed once per
        scenario and variable (on the team's step grid: step 0 is the prior)."""
        cache = self.__dict__.setdefault("_ceilings", {})
        todo = [v for v in variables if v not in cache]
        if todo:
            cache.update(information_ceilings(self, todo))
            cache.update({v: None for v in todo if v not in cache})
        return {v: cache[v] for v in variables if cache[v] is not None}

    def make_centralized(self):
        """The centralized estimator over :attr:`global_variables`, fed every robot's data."""
        gv = self.global_variables
        return centralized(self.prior(gv), {v: self.specs[v].dynamics for v in gv},
                           filter_options=self.filter_options)

    def position(self, v, x):
        """Position components of a value of ``v`` (targets and poses)."""
        idx = self.specs[v].position
        return None if idx is None else np.asarray(x)[list(idx)]

    def is_tree(self):
        """True if the links form a forest (no loop)."""
        return find_loop(self.robots, self.links) is None

    def __repr__(self):
        return "Scenario(%s: %d robots, %d variables)" % (self.name, len(self.robots), len(self.variables))


def find_loop(robots, links):
    """A loop of robot names in the link graph, or ``None`` (union-find, then DFS for the path)."""
    parent = {r: r for r in robots}

    def root(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    adj = {r: [] for r in robots}
    for a, b in links:
        ra, rb = root(a), root(b)
        if ra == rb:
            # path a -> b in the current forest, then back to a
            prev = {a: None}
            stack = [a]
            while stack:
                x = stack.pop()
                for y in adj[x]:
                    if y not in prev:
                        prev[y] = x
                        stack.append(y)
            path = [b]
            while path[-1] != a:
                path.append(prev[path[-1]])
            return path + [b]  # b ... a, then the closing link a-b
        parent[ra] = rb
        adj[a].append(b)
        adj[b].append(a)
    return None


# ---------------------------------------------------------------------------
# Loading: one function per YAML section
# ---------------------------------------------------------------------------
def _dynamics(node, dt, dim_hint):
    """Build a dynamics model from a validated node; returns (model, type, dim)."""
    t = node.string("type", required=True, choices=DYNAMICS_TYPES)
    if t == "static":
        dim = node.number("dim", default=dim_hint, integer=True, low=1)
        if dim is None:
            raise ScenarioError(join(node.path, "dim"), "static dynamics needs a dim")
        model = Static(int(dim))
    elif t == "constant_velocity":
        dim = 4
        model = constant_velocity(dt, matrix(node.raw("Q", required=True), 4, join(node.path, "Q"), psd=True),
                                  name=node.path)
    elif t == "controlled_position":
        dim = 2
        model = controlled_position(matrix(node.raw("Q", required=True), 2, join(node.path, "Q"), psd=True),
                                    name=node.path)
    elif t == "unicycle":
        dim = 3
        model = Unicycle(dt, matrix(node.raw("Q", required=True), 3, join(node.path, "Q"), psd=True), name=node.path)
    else:  # bicycle
        dim = 3
        L = node.number("wheelbase", required=True, low=0, low_open=True)
        model = Bicycle(dt, L, matrix(node.raw("Q", required=True), 3, join(node.path, "Q"), psd=True),
                        name=node.path)
    node.done()
    return model, t, dim


def _sensor(specs, robot, node):
    """Build one sensor's measurement models, checking its variables belong to ``robot``."""
    kind = node.string("type", required=True, choices=SENSOR_TYPES)
    by_name = {v.name: v for v in specs}

    def var(key, kinds):
        name = node.string(key, required=True)
        if name not in by_name:
            raise ScenarioError(join(node.path, key), "unknown variable %r" % (name,))
        v = by_name[name]
        if v not in robot[1]:
            raise ScenarioError(join(node.path, key), "variable %r is not estimated by %s"
                                % (name, robot[0]))
        if v.kind not in kinds:
            raise ScenarioError(join(node.path, key), "variable %r is a %s, expected %s"
                                % (name, v.kind.value, " or ".join(k.value for k in kinds)))
        return v

    label = "%s/%s" % (robot[0], kind)
    models = []
    if kind == "biased_position":
        t = var("target", (Kind.TARGET,))
        s = var("bias", (Kind.BIAS,))
        pos = specs[t].position
        if s.dim != len(pos):
            raise ScenarioError(join(node.path, "bias"), "bias %r has dim %d, target position has %d"
                                % (s.name, s.dim, len(pos)))
        H = np.zeros((len(pos), t.dim))
        for i, j in enumerate(pos):
            H[i, j] = 1.0
        R = matrix(node.raw("R", required=True), len(pos), join(node.path, "R"))
        models.append(LinearMeasurement([(t, H), (s, np.eye(s.dim))], R, name="%s %s" % (label, t.name)))
    elif kind == "bias":
        s = var("bias", (Kind.BIAS,))
        R = matrix(node.raw("R", required=True), s.dim, join(node.path, "R"))
        models.append(LinearMeasurement([(s, np.eye(s.dim))], R, name="%s %s" % (label, s.name)))
    elif kind == "range_bearing_landmarks":
        p = var("pose", (Kind.POSE,))
        R = matrix(node.raw("R", required=True), 2, join(node.path, "R"))
        lms = node.seq("landmarks")
        if not lms:
            raise ScenarioError(join(node.path, "landmarks"), "needs at least one landmark [x, y]")
        for i, lm in enumerate(lms):
            xy = vector(lm, 2, join(join(node.path, "landmarks"), i))
            models.append(RangeBearing(p, R, landmark=xy, name="%s landmark%d" % (label, i)))
    else:
        p = var("pose", (Kind.POSE,))
        t = var("target", (Kind.TARGET,))
        R = matrix(node.raw("R", required=True), 2, join(node.path, "R"))
        models.append(RangeBearing(p, R, target=t, target_xy=specs[t].position,
                                   name="%s %s" % (label, t.name)))
    max_range, min_range = math.inf, 0.0
    if kind in ("range_bearing_landmarks", "range_bearing_target"):
        # leave the key out for an unlimited range (a number must be finite)
        v = node.number("max_range", low=0, low_open=True)
        max_range = math.inf if v is None else v
        min_range = node.number("min_range", default=0.0, low=0)
        if not min_range < max_range:
            raise ScenarioError(join(node.path, "min_range"), "must be below max_range (%g), got %g"
                                % (max_range, min_range))
    node.done()
    return Sensor(kind, models, node.path, max_range, min_range)


class _UniqueKeyLoader(yaml.SafeLoader):
    """YAML's safe loader, except that a key given twice in one mapping is an error (plain YAML
    keeps the last one: a second ``fusion:`` section would silently replace the first)."""

    def construct_mapping(self, node, deep=False):
        first = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            try:
                earlier = first.get(key)
            except TypeError:   # an unhashable key: the base class reports it
                continue
            if earlier is not None:
                raise yaml.constructor.ConstructorError(
                    "while reading a mapping", node.start_mark,
                    "key %r given twice (first on line %d)" % (key, earlier), key_node.start_mark)
            first[key] = key_node.start_mark.line + 1
        return super().construct_mapping(node, deep=deep)


def _read(source):
    """``(mapping, absolute path or None)`` of a scenario file or an already parsed mapping."""
    if isinstance(source, dict):
        return source, None
    if not os.path.exists(source):
        raise ScenarioError("", "scenario file %r does not exist" % (source,))
    with open(source) as f:
        try:
            data = yaml.load(f, Loader=_UniqueKeyLoader)
        except yaml.YAMLError as e:
            raise ScenarioError("", "%s is not valid YAML: %s" % (source, e))
    return data, os.path.abspath(source)


def _optional(root, key):
    """The section ``key`` of the file, or an empty one (all defaults)."""
    return root.node(key, required=False) or Node({}, join(root.path, key))


def _head(root):
    """``scenario:``"""
    n = root.node("scenario")
    d = ScenarioHead
    head = ScenarioHead(name=n.string("name", required=True), dt=n.number("dt", required=True, low=0, low_open=True),
                        steps=n.number("steps", default=d.steps, integer=True, low=1),
                        description=n.string("description", default=d.description))
    n.done()
    return head


def _named_models(root):
    """``models:``: named dynamics nodes (built on first use by a variable)."""
    mn = root.node("models", required=False)
    named = {}
    if mn is not None:
        for name in mn.data:
            named[name] = Node(mn.raw(name), join("models", name))
        mn.done()
    return named


def _variables(root, dt, named):
    """``variables:``: one :class:`VariableSpec` per variable, in file order."""
    vnode = root.node("variables")
    if not vnode.data:
        raise ScenarioError("variables", "needs at least one variable")
    built, specs = {}, {}
    for name in vnode.data:
        n = vnode.node(name)
        kind = n.string("kind", required=True, choices=[k.value for k in Kind])
        dref = n.raw("dynamics", required=True)
        if isinstance(dref, str):
            if dref not in named:
                raise ScenarioError(join(n.path, "dynamics"), "unknown model %r (defined in models: %s)"
                                    % (dref, ", ".join(named) or "none"))
            if dref not in built:
                built[dref] = _dynamics(named[dref], dt, n.data.get("dim"))
            model, dtype, dim = built[dref]
            if dtype == "static" and n.has("dim"):
                dim = n.number("dim", integer=True, low=1)
                model = Static(int(dim))
        else:
            model, dtype, dim = _dynamics(Node(dref, join(n.path, "dynamics")), dt, n.data.get("dim"))
        if n.has("dim"):
            d = n.number("dim", integer=True, low=1)
            if d != dim:
                raise ScenarioError(join(n.path, "dim"), "dim %d does not match %s dynamics (dim %d)"
                                    % (d, dtype, dim))
        v = Variable(name, dim, kind)
        pos = DYNAMICS_TYPES[dtype].position
        if pos is None and kind in ("bias", "target", "landmark"):   # static: all components
            pos = tuple(range(dim))
        pn = n.node("prior")
        mean = vector(pn.raw("mean", required=True), dim, join(pn.path, "mean"))
        cov = matrix(pn.raw("cov", required=True), dim, join(pn.path, "cov"))
        pn.done()
        tv = n.raw("truth")
        specs[v] = VariableSpec(variable=v, dynamics_type=dtype, dynamics=model, position=pos, prior_mean=mean,
                                prior_cov=cov, truth=None if tv is None else vector(tv, dim, join(n.path, "truth")))
        n.done()
    vnode.done()
    return specs


def _robots(root, specs):
    """``robots:``: each robot's variables (scope order), sensors and motion-capture body."""
    by_name = {v.name: v for v in specs}
    rnode = root.node("robots")
    if not rnode.data:
        raise ScenarioError("robots", "needs at least one robot")
    robots = {}
    for rname in rnode.data:
        rn = rnode.node(rname)
        vs = []
        for i, vn in enumerate(rn.seq("variables")):
            p = join(join(rn.path, "variables"), i)
            if not isinstance(vn, str) or vn not in by_name:
                raise ScenarioError(p, "unknown variable %r" % (vn,))
            if by_name[vn] in vs:
                raise ScenarioError(p, "variable %r listed twice" % (vn,))
            vs.append(by_name[vn])
        if not vs:
            raise ScenarioError(join(rn.path, "variables"), "a robot needs at least one variable")
        sensors = [_sensor(specs, (rname, set(vs)), Node(s, join(join(rn.path, "sensors"), i)))
                   for i, s in enumerate(rn.seq("sensors", required=False, default=[]))]
        body = rn.string("vicon_body")
        rn.done()
        robots[rname] = Robot(rname, vs, sensors, vicon_body=body)
    rnode.done()
    return robots


def _network(root, robots):
    """``network:``: validated links (pairs of robots that share a variable) and success_prob."""
    n = _optional(root, "network")
    seen, links = set(), []
    for i, link in enumerate(n.seq("links", required=False, default=[])):
        p = join("network.links", i)
        if not isinstance(link, list) or len(link) != 2 or not all(isinstance(x, str) for x in link):
            raise ScenarioError(p, "a link is a pair of robot names, got %r" % (link,))
        a, b = link
        for x in (a, b):
            if x not in robots:
                raise ScenarioError(p, "unknown robot %r" % (x,))
        if a == b:
            raise ScenarioError(p, "a robot cannot link to itself")
        key = frozenset((a, b))
        if key in seen:
            raise ScenarioError(p, "duplicate link %s-%s" % (a, b))
        seen.add(key)
        if not set(robots[a].variables) & set(robots[b].variables):
            raise ScenarioError(p, "robots %s and %s share no variable" % (a, b))
        links.append((a, b))
    p = n.number("success_prob", default=NetworkSettings.success_prob)
    try:
        p = probability(p, "success_prob")
    except ProbabilityError as e:
        raise ScenarioError(join(n.path, "success_prob"), e.detail)
    out = NetworkSettings(links=tuple(links), success_prob=p)
    n.done()
    return out


def _fusion(root):
    """``fusion:``"""
    n, d = _optional(root, "fusion"), FusionSettings
    out = FusionSettings(rule=n.string("rule", default=d.rule, choices=RULES),
                         conservative=n.string("conservative", default=d.conservative, choices=SCHEMES),
                         ci_criterion=n.string("ci_criterion", default=d.ci_criterion, choices=CI_CRITERIA),
                         cf_fallback=n.string("cf_fallback", default=d.cf_fallback, choices=INTERSECTIONS),
                         cf_resend=n.string("cf_resend", default=d.cf_resend, choices=RESEND))
    n.done()
    return out


def _filter(root):
    """``filter:``"""
    n, d = _optional(root, "filter"), FilterSettings
    out = FilterSettings(max_iterations=n.number("max_iterations", default=d.max_iterations, integer=True, low=1,
                                                 high=50),
                         tolerance=n.number("tolerance", default=d.tolerance, low=0, low_open=True))
    n.done()
    return out


def _truth(root):
    """``truth:``: target and robot motion of simulated runs (see :class:`TargetMotion`, :class:`RobotMotion`)."""
    node = _optional(root, "truth")
    tn, t = _optional(node, "targets"), TargetMotion
    targets = TargetMotion(
        motion=tn.string("motion", default=t.motion, choices=("straight_then_turn", "model")),
        speed=tn.number("speed", default=t.speed, low=0.0),
        straight_time=tn.number("straight_time", default=t.straight_time, low=0, low_open=True),
        turn_time=tn.number("turn_time", default=t.turn_time, low=0, low_open=True),
        turn_angle_mean_deg=tn.number("turn_angle_mean_deg", default=t.turn_angle_mean_deg),
        turn_angle_std_deg=tn.number("turn_angle_std_deg", default=t.turn_angle_std_deg, low=0.0),
        area=tn.number("area", default=t.area, low=0, low_open=True),
        turn_rate_std=tn.number("turn_rate_std", default=t.turn_rate_std, low=0.0))
    tn.done()
    rn, r = _optional(node, "robots"), RobotMotion
    robots = RobotMotion(speed=rn.number("speed", default=r.speed, low=0.0),
                         steer_amplitude=rn.number("steer_amplitude", default=r.steer_amplitude, low=0.0),
                         steer_period=rn.number("steer_period", default=r.steer_period, low=0, low_open=True),
                         turn_rate_amplitude=rn.number("turn_rate_amplitude", default=r.turn_rate_amplitude,
                                                       low=0.0),
                         odometry_std=_odometry_std(rn, r.odometry_std))
    rn.done()
    on, o = _optional(node, "outliers"), MeasurementOutliers
    outliers = MeasurementOutliers(prob=on.number("prob", default=o.prob, low=0.0, high=1.0),
                                   jump_min=on.number("jump_min", default=o.jump_min, low=0.0),
                                   jump_max=on.number("jump_max", default=o.jump_max, low=0.0))
    if outliers.jump_max < outliers.jump_min:
        raise ScenarioError("truth.outliers.jump_max", "jump_max %g is below jump_min %g"
                            % (outliers.jump_max, outliers.jump_min))
    on.done()
    mn, mo = _optional(node, "mocap_outliers"), MocapOutliers
    bodies = mn.raw("bodies", default=[])
    if not isinstance(bodies, list) or not all(isinstance(x, str) for x in bodies):
        raise ScenarioError("truth.mocap_outliers.bodies", "expected a list of target body names")
    mocap = MocapOutliers(radius=mn.number("radius", default=mo.radius, low=0.0),
                          prob=mn.number("prob", default=mo.prob, low=0.0, high=1.0),
                          start=mn.number("start", default=mo.start, low=0.0),
                          duration=mn.number("duration", default=mo.duration, low=0.0),
                          bodies=tuple(bodies),
                          topic_prefix=mn.string("topic_prefix", default=mo.topic_prefix))
    mn.done()
    node.done()
    return TruthSettings(targets=targets, robots=robots, outliers=outliers, mocap_outliers=mocap)


def _odometry_std(rn, default):
    """``truth.robots.odometry_std``: ``[sigma_v, sigma_omega]``, two finite non-negative numbers."""
    p = join(rn.path, "odometry_std")
    value = rn.raw("odometry_std", default=list(default))
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ScenarioError(p, "expected a list [sigma_v, sigma_omega] of 2 numbers, got %r" % (value,))
    for i, x in enumerate(value):
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            raise ScenarioError(join(p, i), "expected a number, got %r" % (x,))
    a = vector(value, 2, p)
    if (a < 0.0).any():
        raise ScenarioError(p, "standard deviations must be non-negative, got %r" % (value,))
    return float(a[0]), float(a[1])


def _vicon(root, specs):
    """``vicon:``: topics and the motion-capture body of each variable (default: its name)."""
    n, d = _optional(root, "vicon"), ViconSettings
    b = n.raw("bodies", default={})
    if not isinstance(b, dict):
        raise ScenarioError("vicon.bodies", "expected a mapping variable -> body name")
    by_name = {v.name: v for v in specs}
    bodies = {}
    for k, body in b.items():
        if k not in by_name:
            raise ScenarioError(join("vicon.bodies", str(k)), "unknown variable %r" % (k,))
        if not isinstance(body, str):
            raise ScenarioError(join("vicon.bodies", k), "body name must be a string")
        bodies[by_name[k]] = body
    for v in specs:
        bodies.setdefault(v, v.name)
    out = ViconSettings(topic_prefix=n.string("topic_prefix", default=d.topic_prefix),
                        frame_id=n.string("frame_id", default=d.frame_id), bodies=bodies,
                        rate=n.number("rate", default=d.rate, low=0, low_open=True))
    n.done()
    return out


def _integrity(root):
    """``integrity:`` (see :class:`IntegritySettings`)."""
    n, d = _optional(root, "integrity"), IntegritySettings
    out = IntegritySettings(
        information_max=n.number("information_max", default=d.information_max, low=0, low_open=True),
        mean_max=n.number("mean_max", default=d.mean_max, low=0, low_open=True),
        r_min=n.number("r_min", default=d.r_min, low=0, low_open=True),
        r_max=n.number("r_max", default=d.r_max, low=0, low_open=True),
        value_max=n.number("value_max", default=d.value_max, low=0, low_open=True),
        future_steps=n.number("future_steps", default=d.future_steps, integer=True, low=0),
        stamp_future=n.number("stamp_future", default=d.stamp_future, low=0.0),
        max_pending=n.number("max_pending", default=d.max_pending, integer=True, low=1),
        consistency=n.number("consistency", default=d.consistency, low=0.0, high=1.0) or None,
        nis=n.number("nis", default=d.nis, low=0.0, high=1.0) or None,
        ceiling_margin=n.number("ceiling_margin", default=d.ceiling_margin, low=0.0) or None,
        ceiling_rate=n.number("ceiling_rate", default=d.ceiling_rate, low=0, low_open=True),
        ceiling_min_range=n.number("ceiling_min_range", default=d.ceiling_min_range, low=0, low_open=True),
        consistency_window=n.number("consistency_window", default=d.consistency_window, integer=True, low=0),
        trust_failures=n.number("trust_failures", default=d.trust_failures, integer=True, low=1),
        trust_window=n.number("trust_window", default=d.trust_window, integer=True, low=1),
        quarantine_time=n.number("quarantine_time", default=d.quarantine_time, low=0.0),
        lockin_window=n.number("lockin_window", default=d.lockin_window, integer=True, low=0),
        lockin_gated=n.number("lockin_gated", default=d.lockin_gated, integer=True, low=1),
        recovery_time=n.number("recovery_time", default=d.recovery_time, low=0.0))
    if out.r_min >= out.r_max:
        raise ScenarioError("integrity.r_min", "r_min %g must be below r_max %g" % (out.r_min, out.r_max))
    if out.ceiling_margin is not None and out.ceiling_margin < 1.0:
        raise ScenarioError("integrity.ceiling_margin", "ceiling_margin %g is below 1: honest messages would "
                            "be rejected (0 turns the check off)" % out.ceiling_margin)
    if out.lockin_window and out.lockin_gated > out.lockin_window:
        raise ScenarioError("integrity.lockin_gated", "lockin_gated %d exceeds lockin_window %d"
                            % (out.lockin_gated, out.lockin_window))
    n.done()
    return out


def load_scenario(source):
    """Load and validate a scenario.

    Parameters
    ----------
    source : str or dict
        Path of a YAML file, or the already-parsed mapping.

    Raises
    ------
    ScenarioError
        With the key path of the first problem found.
    """
    data, path = _read(source)
    if data is None:
        raise ScenarioError("", "scenario is empty")
    root = Node(data, "")
    head = _head(root)
    specs = _variables(root, head.dt, _named_models(root))
    robots = _robots(root, specs)
    network = _network(root, robots)
    fusion = _fusion(root)
    check_topology(robots, network.links, fusion.rule)
    sc = Scenario(head, specs, robots, network, fusion, _filter(root), _truth(root), _vicon(root, specs),
                  _integrity(root), data, path)
    root.done()
    return sc


def check_topology(robots, links, rule):
    """``hs_cf`` needs an acyclic network (channel filters double count on loops)."""
    if rule == "hs_cf":
        loop = find_loop(robots, links)
        if loop is not None:
            raise ScenarioError("network.links", "hs_cf (channel filters) needs a tree network, but the "
                                "links form a loop %s; use hs_ci or hs_ici on graphs with loops" % "-".join(loop))
