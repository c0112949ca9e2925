"""Private-parameter loading with start-up errors that name the parameter."""
import sys

import rospy

from ..engine.conservative import SCHEMES
from ..engine.fusion import RULES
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


def number(name, default=None, low=None, high=None, required=False):
    v = get(name, default, required)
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


def fusion_settings(sc):
    rule = get("rule", sc.rule)
    if rule not in RULES:
        raise ParamError("parameter %s = %r is not a fusion rule (known: %s)"
                         % (rospy.resolve_name("~rule"), rule, ", ".join(sorted(RULES))))
    cons = get("conservative", sc.conservative)
    if cons not in SCHEMES:
        raise ParamError("parameter %s = %r is unknown (known: %s)"
                         % (rospy.resolve_name("~conservative"), cons, ", ".join(sorted(SCHEMES))))
    p = number("success_prob", sc.success_prob, 0.0, 1.0)
    return rule, cons, p


def fail(node, err):
    """Log a start-up error naming the parameter and exit with status 2."""
    msg = "%s: %s" % (node, err)
    rospy.logfatal(msg)
    sys.stderr.write(msg + "\n")
    sys.exit(2)
