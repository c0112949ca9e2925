"""The operator's view of a team: markers for rviz (``config/team.rviz``).

Subscribes to the motion capture of every target and robot body of the scenario and to every
fusion ack (``/<robot>/fusion/ack_to_<peer>``), and publishes, at ``~rate`` Hz (default 5):

* ``/team/truth`` (visualization_msgs/MarkerArray): a sphere per target at its motion-capture
  position (grey) and a cylinder with the robot's name per robot body, in the robot's colour;
* ``/team/links``: a line per link between the two robots' bodies, coloured by the last fusion
  outcome of either direction - green fused, orange dropped (success-probability draw), red
  rejected or late/stale (any other reason), grey nothing yet;
* ``/team/estimates``: every robot's target estimates (``/<robot>/estimate``, fused) as 2-sigma
  ellipses in the robot's colour (:data:`COLORS`, the same as the fusion nodes' ``ellipses``), so
  that a played bag, which holds the estimates, shows them too. Estimates are decoded with the
  definition their publisher sends (rospy.AnyMsg), so a bag recorded with an older
  ``fgddf_ros/Estimate`` (fewer fields) shows as well. Private parameters: ``~scenario`` (required),
``~rate`` (float Hz, 5), ``~topic_prefix`` (the scenario's ``vicon.topic_prefix``).
"""
import threading

import genpy
import genpy.dynamic
import numpy as np
import rospy
from geometry_msgs.msg import Point, PoseStamped
from visualization_msgs.msg import Marker, MarkerArray

from ..engine import Kind
from ..engine.errors import FgddfError
from ..msg import FusionAck
from ..runtime import wire
from . import params

NODE = "fgddf_team_view"
#: one colour per robot, in the scenario's robot order (RGB), repeated for larger teams
COLORS = ((0.12, 0.47, 0.71), (0.84, 0.15, 0.16), (0.17, 0.63, 0.17), (0.58, 0.40, 0.74),
          (1.0, 0.5, 0.05), (0.55, 0.34, 0.29), (0.89, 0.47, 0.76), (0.74, 0.74, 0.13))
#: link colour per last outcome
OUTCOME_COLORS = {"fused": (0.1, 0.8, 0.1), "dropped": (1.0, 0.6, 0.0), "rejected": (0.9, 0.1, 0.1),
                  "none": (0.6, 0.6, 0.6)}


#: genpy.dynamic.generate_dynamic writes and imports a temporary module: one call at a time in the
#: process (concurrent calls from two subscriber threads left a generated class without its helpers)
_GENERATE = threading.Lock()


def robot_color(sc, robot):
    """The colour of ``robot`` (its index in the scenario's robot order)."""
    return COLORS[list(sc.robots).index(robot) % len(COLORS)]


def outcome(ack):
    """``fused``, ``dropped`` or ``rejected`` (every other reason) of one ack."""
    if ack.fused:
        return "fused"
    return "dropped" if ack.reason == "dropped" else "rejected"


class TeamView:
    def __init__(self, sc, prefix):
        self.sc = sc
        self.lock = threading.Lock()
        self.pos = {}        # body -> (x, y)
        self.last = {}       # frozenset(link) -> outcome
        self.frame = sc.vicon.frame_id
        self.targets = [(sc.vicon.bodies[v], v.name) for v in sc.global_variables
                        if v.kind is Kind.TARGET and v in sc.vicon.bodies]
        self.robots = [(rb.vicon_body, name) for name, rb in sc.robots.items() if rb.vicon_body]
        self.subs = [rospy.Subscriber("%s/%s/pose" % (prefix, b), PoseStamped, self._pose, callback_args=b,
                                      queue_size=5) for b, _ in self.targets + self.robots]
        for a, b in sc.links:
            for s, r in ((a, b), (b, a)):
                self.subs.append(rospy.Subscriber("/%s/fusion/ack_to_%s" % (r, s), FusionAck, self._ack,
                                                  callback_args=frozenset((a, b)), queue_size=20))
        self.est = {}        # robot -> last EstimateRecord
        self.types = {}      # md5sum -> message class generated from the publisher's definition
        for r in sc.robots:
            self.subs.append(rospy.Subscriber("/%s/estimate" % r, rospy.AnyMsg, self._estimate, queue_size=5))
        self.pub_est = rospy.Publisher("/team/estimates", MarkerArray, queue_size=2)
        self.pub_truth = rospy.Publisher("/team/truth", MarkerArray, queue_size=2)
        self.pub_links = rospy.Publisher("/team/links", MarkerArray, queue_size=2)

    def _pose(self, m, body):
        with self.lock:
            self.pos[body] = (m.pose.position.x, m.pose.position.y)

    def _decode(self, raw):
        """A received ``fgddf_ros/Estimate`` of any version, by its publisher's definition."""
        h = raw._connection_header
        if h.get("type") != "fgddf_ros/Estimate":   # a foreign publisher on the topic: not decoded at all
            raise ValueError("type %r" % (h.get("type"),))
        with _GENERATE:   # one subscriber thread per robot; generate_dynamic is not thread-safe
            cls = self.types.get(h["md5sum"])
            if cls is None:
                classes = genpy.dynamic.generate_dynamic(h["type"], h["message_definition"])
                cls = self.types[h["md5sum"]] = classes[h["type"]]
        return cls().deserialize(raw._buff)

    def _estimate(self, raw):
        try:
            rec = wire.decode_estimate(self._decode(raw))
        except (FgddfError, KeyError, ValueError, AttributeError, genpy.DeserializationError):   # not drawn
            return
        if rec.robot in self.sc.robots:
            with self.lock:
                self.est[rec.robot] = rec

    def _ack(self, m, link):
        with self.lock:
            self.last[link] = outcome(m)

    def _marker(self, ns, i, typ, rgb, scale):
        m = Marker()
        m.header.frame_id = self.frame
        m.header.stamp = rospy.Time.now()
        m.ns, m.id, m.type, m.action = ns, i, typ, Marker.ADD
        m.pose.orientation.w = 1.0
        m.scale.x, m.scale.y, m.scale.z = scale
        m.color.r, m.color.g, m.color.b, m.color.a = rgb[0], rgb[1], rgb[2], 1.0
        return m

    def ellipses(self):
        """Every robot's target estimates as 2-sigma ellipses (MarkerArray)."""
        with self.lock:
            est = dict(self.est)
        out = MarkerArray()
        for robot, rec in est.items():
            for i, name in enumerate(rec.variables):
                v = self.sc.variable(name)
                if v.kind is not Kind.TARGET:
                    continue
                s, pos = rec.block(name), list(self.sc.specs[v].position)
                mu, P = rec.mean[s][pos], rec.cov[s, s][np.ix_(pos, pos)]
                m = self._marker("%s/2sigma" % robot, i, Marker.LINE_STRIP, robot_color(self.sc, robot),
                                 (0.04, 0.0, 0.0))
                w, V = np.linalg.eigh(P)
                if w.min() <= 0:   # not drawable; the fusion node's diagnostics report non-PSD estimates
                    continue
                A = V * (2.0 * np.sqrt(w))
                for a in np.linspace(0.0, 2 * np.pi, 33):
                    q = mu + A @ np.array([np.cos(a), np.sin(a)])
                    m.points.append(Point(float(q[0]), float(q[1]), 0.1))
                out.markers.append(m)
        return out

    def markers(self):
        """``(truth, links)`` MarkerArrays of the current state."""
        with self.lock:
            pos, last = dict(self.pos), dict(self.last)
        truth, links = MarkerArray(), MarkerArray()
        for i, (body, name) in enumerate(self.targets):
            if body in pos:
                m = self._marker("targets", i, Marker.SPHERE, (0.5, 0.5, 0.5), (0.25, 0.25, 0.25))
                m.pose.position.x, m.pose.position.y = pos[body]
                truth.markers.append(m)
        by_robot = {}
        for i, (body, name) in enumerate(self.robots):
            if body not in pos:
                continue
            by_robot[name] = pos[body]
            m = self._marker("robots", i, Marker.CYLINDER, robot_color(self.sc, name), (0.5, 0.5, 0.3))
            m.pose.position.x, m.pose.position.y = pos[body]
            truth.markers.append(m)
            t = self._marker("robot_names", i, Marker.TEXT_VIEW_FACING, (1.0, 1.0, 1.0), (0.3, 0.3, 0.3))
            t.pose.position.x, t.pose.position.y, t.pose.position.z = pos[body][0], pos[body][1], 0.6
            t.text = name
            truth.markers.append(t)
        for i, (a, b) in enumerate(self.sc.links):
            if a not in by_robot or b not in by_robot:
                continue
            m = self._marker("links", i, Marker.LINE_LIST, OUTCOME_COLORS[last.get(frozenset((a, b)), "none")],
                             (0.08, 0.0, 0.0))
            m.points = [Point(by_robot[a][0], by_robot[a][1], 0.2), Point(by_robot[b][0], by_robot[b][1], 0.2)]
            links.markers.append(m)
        return truth, links

    def spin(self, rate):
        r = rospy.Rate(rate)
        while not rospy.is_shutdown():
            truth, links = self.markers()
            self.pub_truth.publish(truth)
            self.pub_links.publish(links)
            self.pub_est.publish(self.ellipses())
            try:
                r.sleep()
            except (rospy.ROSInterruptException, rospy.ROSTimeMovedBackwardsException):
                break


def main():
    rospy.init_node(NODE)
    try:
        sc = params.scenario()
        rate = params.number("rate", 5.0, 0.1, 100.0)
        prefix = params.get("topic_prefix", sc.vicon.topic_prefix)
    except (params.ParamError, FgddfError) as e:
        params.fail(rospy.get_name(), e)
    TeamView(sc, prefix).spin(rate)
