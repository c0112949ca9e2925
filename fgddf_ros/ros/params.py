"""Private-parameter loading with start-up errors that name the parameter."""
import sys

import rospy

from ..runtime.node_settings import PARAMETERS, NodeSettings, SettingsError
from ..scenario.yaml_nodes import ScenarioError
from ..scenario.loader import load_scenario


class ParamError(Exception):
    """A private parameter is missing or invalid; the message names it."""


def get(name, default=None, required=False):
    key = "~" + name
    if not rospy.has_param(key):
        if required:
            raise ParamError("parameter %s is required but not set" % rospy.resolve_name(key))
        return default
    return rospy.get_param(key)


def number(name, default=None, low=None, high=None, required=False, old=None):
    """``~name`` as a float in [low, high]; ``old``: its deprecated former name (see :func:`renamed`)."""
    v = renamed(name, old, default) if old else get(name, default, required)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ParamError("parameter %s must be a number, got %r" % (rospy.resolve_name("~" + name), v))
    if (low is not None and v < low) or (high is not None and v > high):
        raise ParamError("parameter %s = %r is outside [%s, %s]" % (rospy.resolve_name("~" + name), v,
                                                                    low, high))
    return float(v)


def scenario():
    """The scenario of ``~scenario`` (required), loaded and validated."""
    path = get("scenario", required=True)
    try:
        return load_scenario(path)
    except ScenarioError as e:
        raise ParamError("parameter %s: %s" % (rospy.resolve_name("~scenario"), e))


def common():
    """``(scenario, robot)`` from ``~scenario`` and ``~robot`` (both required, validated)."""
    sc = scenario()
    robot = get("robot", required=True)
    if robot not in sc.robots:
        raise ParamError("parameter %s = %r is not a robot of %s (robots: %s)"
                         % (rospy.resolve_name("~robot"), robot, sc.name, ", ".join(sc.robots)))
    return sc, robot


def renamed(name, old, default=None):
    """``~name``, or its deprecated former name ``~old`` (logged) when only that is set."""
    if rospy.has_param("~" + old):
        if rospy.has_param("~" + name):
            raise ParamError("parameter %s is set together with its deprecated name %s: set %s only"
                             % (rospy.resolve_name("~" + name), rospy.resolve_name("~" + old),
                                rospy.resolve_name("~" + name)))
        rospy.logwarn("parameter %s is deprecated: set %s instead" % (rospy.resolve_name("~" + old),
                                                                       rospy.resolve_name("~" + name)))
        return rospy.get_param("~" + old)
    return get(name, default)


#: fusion-node parameters with a deprecated former name: {name: old name}
RENAMED = {"sensor_min_period": "min_period"}


def node_settings(sc, robot, **values):
    """The :class:`~fgddf_ros.runtime.node_settings.NodeSettings` of ``robot`` from the node's
    private parameters: ``~<field>`` for each field in
    :data:`~fgddf_ros.runtime.node_settings.PARAMETERS` that is set (the others: the defaults),
    and ``values`` for the fields the node sets itself. An invalid value is a
    :class:`ParamError` naming the parameter."""
    given = dict(values)
    for name in PARAMETERS:
        v = renamed(name, RENAMED[name]) if name in RENAMED else get(name)
        if v is not None:
            given[name] = v
    try:
        return NodeSettings.for_robot(sc, robot, **given)
    except SettingsError as e:
        if e.field in PARAMETERS:
            old = RENAMED.get(e.field)   # the value came from the deprecated name: name that one
            name = old if old is not None and rospy.has_param("~" + old) else e.field
            raise ParamError("parameter %s: %s" % (rospy.resolve_name("~" + name), e.detail))
        raise ParamError("setting %s: %s" % (e.field, e.detail))


def fail(node, err):
    """Log a start-up error naming the parameter and exit with status 2."""
    msg = "%s: %s" % (node, err)
    rospy.logfatal(msg)
    sys.stderr.write(msg + "\n")
    sys.exit(2)
