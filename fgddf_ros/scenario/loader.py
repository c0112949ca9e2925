"""One scenario schema, validated at load, for Monte Carlo, the ROS nodes and replay.

A scenario file (YAML, see ``config/*.yaml`` for commented templates) describes the
variables (name, kind, dynamics, prior, optional true value), the robots (which
variables each estimates, its sensors), the network (links, message success
probability), the fusion settings and how the truth is simulated. Errors name the
key path: ``robots.robot2.variables[1]: unknown variable 'T9'``.
"""
import os

import numpy as np
import yaml

from ..engine import (Agent, Bicycle, InfoGaussian, Kind, LinearMeasurement, RangeBearing, Static,
                     Variable, centralized, constant_velocity, controlled_position, product_of)
from ..engine.conservative import SCHEMES
from ..engine.fusion import RULES
from .yaml_nodes import Node, ScenarioError, join, matrix, vector

#: dynamics types: dimension, position components (for RMSE and range-bearing), angle components
DYNAMICS = {
    "static": (None, None, ()),
    "constant_velocity": (4, (0, 2), ()),
    "controlled_position": (2, (0, 1), ()),
    "bicycle": (3, (0, 1), (2,)),
}
SENSORS = ("biased_position", "bias", "range_bearing_landmarks", "range_bearing_target")


class Sensor:
    """A configured sensor of one robot: its measurement models and settings."""

    def __init__(self, kind, models, path):
        self.kind = kind
        self.models = models
        self.path = path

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
    """A validated scenario. Build with :func:`load_scenario`."""

    def __init__(self):
        self.name = ""
        self.source = None
        self.dt = 0.1
        self.steps = 200
        self.variables = {}        # name -> Variable (file order)
        self.dynamics = {}         # Variable -> Dynamics
        self.dynamics_type = {}    # Variable -> type name
        self.position_indices = {}  # Variable -> tuple of position components
        self.prior_moments = {}    # Variable -> (mean, cov)
        self.truth_values = {}     # Variable -> initial true value or None
        self.robots = {}           # name -> Robot
        self.links = []            # list of (robot_a, robot_b)
        self.success_prob = 1.0
        self.rule = "hs_cf"
        self.conservative = "conditional"
        self.ci_criterion = "logdet"
        self.filter_options = {"max_iterations": 1, "tolerance": 1e-3}
        self.truth = {}            # truth-simulation settings (validated dicts)
        self.vicon = {}            # motion-capture settings
        self.raw = None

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
        return product_of([InfoGaussian.from_moments([v], *self.prior_moments[v]) for v in variables])

    def make_agent(self, robot, rule=None, conservative=None, ci_criterion=None):
        """The :class:`~fgddf_ros.engine.Agent` of ``robot`` with this scenario's settings."""
        if robot not in self.robots:
            raise ScenarioError("robots", "unknown robot %r (known: %s)" % (robot, ", ".join(self.robots)))
        r = self.robots[robot]
        rule = rule or self.rule
        opts = {"criterion": ci_criterion or self.ci_criterion} if rule == "hs_ci" else {}
        return Agent(robot, self.prior(r.variables), {v: self.dynamics[v] for v in r.variables},
                     self.neighbours(robot), rule=rule, conservative=conservative or self.conservative,
                     holders=self.holders, rule_options=opts, filter_options=self.filter_options)

    def make_centralized(self):
        """The centralized estimator over :attr:`global_variables`, fed every robot's data."""
        gv = self.global_variables
        return centralized(self.prior(gv), {v: self.dynamics[v] for v in gv},
                           filter_options=self.filter_options)

    def position(self, v, x):
        """Position components of a value of ``v`` (targets and poses)."""
        idx = self.position_indices.get(v)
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
# Loading
# ---------------------------------------------------------------------------
def _dynamics(node, dt, dim_hint):
    """Build a dynamics model from a validated node; returns (model, type, dim)."""
    t = node.string("type", required=True, choices=DYNAMICS)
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
    else:  # bicycle
        dim = 3
        L = node.number("wheelbase", required=True, low=0, low_open=True)
        model = Bicycle(dt, L, matrix(node.raw("Q", required=True), 3, join(node.path, "Q"), psd=True),
                        name=node.path)
    node.done()
    return model, t, dim


def _sensor(sc, robot, node):
    """Build one sensor's measurement models, checking its variables belong to ``robot``."""
    kind = node.string("type", required=True, choices=SENSORS)
    def var(key, kinds):
        name = node.string(key, required=True)
        if name not in sc.variables:
            raise ScenarioError(join(node.path, key), "unknown variable %r" % (name,))
        v = sc.variables[name]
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
        pos = sc.position_indices[t]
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
        models.append(RangeBearing(p, R, target=t, target_xy=sc.position_indices[t],
                                   name="%s %s" % (label, t.name)))
    node.done()
    return Sensor(kind, models, node.path)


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
    sc = Scenario()
    if isinstance(source, dict):
        data = source
    else:
        sc.source = os.path.abspath(source)
        if not os.path.exists(source):
            raise ScenarioError("", "scenario file %r does not exist" % (source,))
        with open(source) as f:
            try:
                data = yaml.safe_load(f)
            except yaml.YAMLError as e:
                raise ScenarioError("", "%s is not valid YAML: %s" % (source, e))
    if data is None:
        raise ScenarioError("", "scenario is empty")
    sc.raw = data
    root = Node(data, "")

    head = root.node("scenario")
    sc.name = head.string("name", required=True)
    sc.dt = head.number("dt", required=True, low=0, low_open=True)
    sc.steps = head.number("steps", default=200, integer=True, low=1)
    head.string("description", default="")
    head.done()

    # named dynamics models
    models_node = root.node("models", required=False)
    named = {}
    if models_node is not None:
        for name in models_node.data:
            named[name] = Node(models_node.raw(name), join("models", name))
        models_node.done()
    built = {}

    vnode = root.node("variables")
    if not vnode.data:
        raise ScenarioError("variables", "needs at least one variable")
    for name in vnode.data:
        n = vnode.node(name)
        kind = n.string("kind", required=True, choices=[k.value for k in Kind])
        dref = n.raw("dynamics", required=True)
        if isinstance(dref, str):
            if dref not in named:
                raise ScenarioError(join(n.path, "dynamics"), "unknown model %r (defined in models: %s)"
                                    % (dref, ", ".join(named) or "none"))
            if dref not in built:
                built[dref] = _dynamics(named[dref], sc.dt, n.data.get("dim"))
            model, dtype, dim = built[dref]
            if dtype == "static" and n.has("dim"):
                dim = n.number("dim", integer=True, low=1)
                model = Static(int(dim))
        else:
            model, dtype, dim = _dynamics(Node(dref, join(n.path, "dynamics")), sc.dt, n.data.get("dim"))
        if n.has("dim"):
            d = n.number("dim", integer=True, low=1)
            if d != dim:
                raise ScenarioError(join(n.path, "dim"), "dim %d does not match %s dynamics (dim %d)"
                                    % (d, dtype, dim))
        v = Variable(name, dim, kind)
        sc.variables[name] = v
        sc.dynamics[v] = model
        sc.dynamics_type[v] = dtype
        pos = DYNAMICS[dtype][1]
        if pos is None and kind in ("bias", "target", "landmark"):   # static: all components
            pos = tuple(range(dim))
        if pos is not None:
            sc.position_indices[v] = pos
        pn = n.node("prior")
        mean = vector(pn.raw("mean", required=True), dim, join(pn.path, "mean"))
        cov = matrix(pn.raw("cov", required=True), dim, join(pn.path, "cov"))
        pn.done()
        sc.prior_moments[v] = (mean, cov)
        tv = n.raw("truth")
        sc.truth_values[v] = None if tv is None else vector(tv, dim, join(n.path, "truth"))
        n.done()
    vnode.done()

    rnode = root.node("robots")
    if not rnode.data:
        raise ScenarioError("robots", "needs at least one robot")
    for rname in rnode.data:
        rn = rnode.node(rname)
        vlist = rn.seq("variables")
        vs = []
        for i, vn in enumerate(vlist):
            p = join(join(rn.path, "variables"), i)
            if not isinstance(vn, str) or vn not in sc.variables:
                raise ScenarioError(p, "unknown variable %r" % (vn,))
            if sc.variables[vn] in vs:
                raise ScenarioError(p, "variable %r listed twice" % (vn,))
            vs.append(sc.variables[vn])
        if not vs:
            raise ScenarioError(join(rn.path, "variables"), "a robot needs at least one variable")
        sensors = []
        for i, s in enumerate(rn.seq("sensors", required=False, default=[])):
            sensors.append(_sensor(sc, (rname, set(vs)), Node(s, join(join(rn.path, "sensors"), i))))
        body = rn.string("vicon_body")
        rn.done()
        sc.robots[rname] = Robot(rname, vs, sensors, vicon_body=body)
    rnode.done()

    nnode = root.node("network", required=False) or Node({}, "network")
    seen = set()
    for i, link in enumerate(nnode.seq("links", required=False, default=[])):
        p = join("network.links", i)
        if not isinstance(link, list) or len(link) != 2 or not all(isinstance(x, str) for x in link):
            raise ScenarioError(p, "a link is a pair of robot names, got %r" % (link,))
        a, b = link
        for x in (a, b):
            if x not in sc.robots:
                raise ScenarioError(p, "unknown robot %r" % (x,))
        if a == b:
            raise ScenarioError(p, "a robot cannot link to itself")
        key = frozenset((a, b))
        if key in seen:
            raise ScenarioError(p, "duplicate link %s-%s" % (a, b))
        seen.add(key)
        if not set(sc.robots[a].variables) & set(sc.robots[b].variables):
            raise ScenarioError(p, "robots %s and %s share no variable" % (a, b))
        sc.links.append((a, b))
    sc.success_prob = nnode.number("success_prob", default=1.0, low=0.0, high=1.0)
    nnode.done()

    fnode = root.node("fusion", required=False) or Node({}, "fusion")
    sc.rule = fnode.string("rule", default="hs_cf", choices=RULES)
    sc.conservative = fnode.string("conservative", default="conditional", choices=SCHEMES)
    sc.ci_criterion = fnode.string("ci_criterion", default="logdet", choices=("logdet", "trace"))
    fnode.done()
    check_topology(sc, sc.rule)

    fl = root.node("filter", required=False) or Node({}, "filter")
    sc.filter_options = {
        "max_iterations": fl.number("max_iterations", default=1, integer=True, low=1, high=50),
        "tolerance": fl.number("tolerance", default=1e-3, low=0, low_open=True),
    }
    fl.done()

    tnode = root.node("truth", required=False) or Node({}, "truth")
    sc.truth = _truth_settings(tnode, sc)
    tnode.done()
    vic = root.node("vicon", required=False) or Node({}, "vicon")
    sc.vicon = {
        "topic_prefix": vic.string("topic_prefix", default="/vrpn_client_node"),
        "frame_id": vic.string("frame_id", default="world"),
        "bodies": _bodies(vic, sc),
        "rate": vic.number("rate", default=None, low=0, low_open=True),
    }
    vic.done()
    root.done()
    return sc


def check_topology(sc, rule):
    """``hs_cf`` needs an acyclic network (channel filters double count on loops)."""
    if rule == "hs_cf":
        loop = find_loop(sc.robots, sc.links)
        if loop is not None:
            raise ScenarioError("network.links", "hs_cf (channel filters) needs a tree network, but the "
                                "links form a loop %s; use hs_ci on graphs with loops" % "-".join(loop))


def _bodies(node, sc):
    """``vicon.bodies``: motion-capture body name of each target (default: its variable name)."""
    b = node.raw("bodies", default={})
    if not isinstance(b, dict):
        raise ScenarioError("vicon.bodies", "expected a mapping variable -> body name")
    out = {}
    for k, v in b.items():
        if k not in sc.variables:
            raise ScenarioError(join("vicon.bodies", str(k)), "unknown variable %r" % (k,))
        if not isinstance(v, str):
            raise ScenarioError(join("vicon.bodies", k), "body name must be a string")
        out[sc.variables[k]] = v
    for v in sc.variables.values():
        out.setdefault(v, v.name)
    return out


def _truth_settings(node, sc):
    """Validated truth-simulation settings (see the templates in config/)."""
    out = {}
    tn = node.node("targets", required=False)
    if tn is not None:
        t = tn.string("motion", default="model", choices=("straight_then_turn", "model"))
        out["targets"] = {
            "motion": t,
            "speed": tn.number("speed", default=0.5, low=0.0),
            "straight_time": tn.number("straight_time", default=4.0, low=0, low_open=True),
            "turn_time": tn.number("turn_time", default=0.5, low=0, low_open=True),
            "turn_angle_mean_deg": tn.number("turn_angle_mean_deg", default=90.0),
            "turn_angle_std_deg": tn.number("turn_angle_std_deg", default=25.0, low=0.0),
            "area": tn.number("area", default=10.0, low=0, low_open=True),
            "turn_rate_std": tn.number("turn_rate_std", default=0.05, low=0.0),
        }
        tn.done()
    else:
        out["targets"] = {"motion": "model", "speed": 0.5, "turn_rate_std": 0.05}
    rn = node.node("robots", required=False)
    if rn is not None:
        out["robots"] = {
            "speed": rn.number("speed", default=1.0, low=0.0),
            "steer_amplitude": rn.number("steer_amplitude", default=0.1, low=0.0),
            "steer_period": rn.number("steer_period", default=20.0, low=0, low_open=True),
        }
        rn.done()
    else:
        out["robots"] = {"speed": 1.0, "steer_amplitude": 0.1, "steer_period": 20.0}
    return out
