"""Vicon-style measurement node: motion-capture poses in, a robot's measurements out.

Subscribes to ``<topic_prefix>/<body>/pose`` (geometry_msgs/PoseStamped, as published by
vrpn_client_ros; remap as needed) for the robot's targets and its own body, and
publishes on ``measurements`` (fgddf_ros/Measurement), stamped with the pose time:

* relative target measurements :math:`y = [x_t, y_t] + s + v` for each ``biased_position``
  sensor, on each pose of the target body;
* landmark measurements :math:`m = s + v` for each ``bias`` sensor, on each pose of the
  robot's own body (``robots.<robot>.vicon_body``), or every dt if it has none.

``s`` is the robot's true bias (``variables.<S>.truth`` in the scenario) and
:math:`v \\sim \\mathcal N(0, R)` with the sensor's R. The noise is a function of
(seed, robot, sensor, stamp): each draw comes from a generator seeded with
``[seed, robot index, sensor index, stamp sec, stamp nsec]``, so two runs with the same
seed give the same value for the same sensor and stamp whatever the order in which the
subscriber threads run, and whichever poses the rate limit skipped.

Private parameters: ``~scenario`` (required), ``~robot`` (required), ``~seed`` (int, 0),
``~topic_prefix`` (scenario's ``vicon.topic_prefix``), ``~sensor_min_period`` (float s, 0.5 dt:
per sensor, poses closer than this to the previous measurement are skipped; the fusion node's
parameter of the same name must not exceed it; ``~min_period``, its former name, is read with a
deprecation warning), ``~connect_wait``
(float s, 2.0: before it takes the first pose, the node waits at most this long (wall) for the
subscribers of ``measurements`` that the master already lists - the fusion node, a recorder - to
connect, so that a robot started after the recorder has its first measurements in the bag; a
replay needs every measurement the fusion node used), ``~diagnostics_period`` (float s, 1.0).

On ``/diagnostics`` (diagnostic_updater: status ``<node>: measurements``, e.g.
``robot2/vicon: measurements``) it reports the measurements published and the poses rejected
per reason (``rejected/<reason>``); WARN in a period that rejected any.
"""
import math
import threading

import numpy as np
import rospy
import diagnostic_updater
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped

from ..engine.errors import FgddfError
from ..msg import Measurement as MeasurementMsg
from ..runtime.node_settings import SENSOR_MIN_PERIOD_SHARE
from . import connections, convert, params
from .throttle import ReasonThrottle

NODE = "fgddf_vicon"


class ViconNode:
    def __init__(self):
        sc, robot = params.common()
        self.sc, self.robot = sc, robot
        seed = int(params.number("seed", 0))
        prefix = params.get("topic_prefix", sc.vicon.topic_prefix)
        # the fusion node's early-processing window has the same name and default (NodeSettings)
        self.sensor_min_period = params.number("sensor_min_period", SENSOR_MIN_PERIOD_SHARE * sc.dt, 0.0,
                                               old="min_period")
        self.frame = sc.vicon.frame_id
        self.seed, self.robot_index = seed, list(sc.robots).index(robot)
        # queue: ~20-100 measurements/s; 1000 keeps 10 s of them for a subscriber that stalls
        self.pub = rospy.Publisher("measurements", MeasurementMsg, queue_size=1000)
        connections.wait_for_connections([(self.pub.resolved_name, self.pub)], "subscribers",
                                         params.number("connect_wait", 2.0, 0.0))
        self.lock = threading.Lock()   # seq and the rate limiter are shared by subscriber threads
        self.updater = diagnostic_updater.Updater()   # /diagnostics: "<node>: measurements"
        self.updater.setHardwareID(robot)
        self.updater.add("measurements", self._status)
        self.diag_before = 0   # poses rejected up to the last diagnostics
        period = params.number("diagnostics_period", 1.0, 0.01)
        self.seq = 0
        self.rejected = {}    # reason -> poses rejected
        self.throttle = ReasonThrottle(rospy.logwarn, 5.0)
        self.last = {}
        self.subs = []
        bias_sensors = []
        rb = sc.robots[robot]
        self.sensor_index = {}
        for i, sensor in enumerate(rb.sensors):
            m = sensor.models[0]
            self.sensor_index[m.name] = i
            if sensor.kind == "biased_position":
                t, s = m.variables
                truth = self._truth(s)
                topic = "%s/%s/pose" % (prefix, sc.vicon.bodies[t])
                self.subs.append(rospy.Subscriber(topic, PoseStamped, self._target_cb,
                                                  callback_args=(sensor, m, truth), queue_size=200))
                rospy.loginfo("%s: %s from %s" % (robot, m.name, topic))
            elif sensor.kind == "bias":
                bias_sensors.append((sensor, m, self._truth(m.variables[0])))
            else:
                rospy.logwarn("%s: sensor %s is not produced from motion capture" % (robot, sensor.kind))
        if bias_sensors:
            if rb.vicon_body:
                topic = "%s/%s/pose" % (prefix, rb.vicon_body)
                self.subs.append(rospy.Subscriber(topic, PoseStamped, self._own_cb, callback_args=bias_sensors,
                                                  queue_size=200))
            else:
                self.timer = rospy.Timer(rospy.Duration(sc.dt), lambda e: self._bias(bias_sensors,
                                                                                     rospy.Time.now()))
        self.diag_timer = rospy.Timer(rospy.Duration(period), self.publish_diagnostics)

    def _truth(self, s):
        v = self.sc.specs[s].truth
        if v is None:
            raise params.ParamError("parameter %s: variable %s has no `truth` (the true bias added to "
                                    "motion-capture data)" % (rospy.resolve_name("~scenario"), s.name))
        return v

    def publish_diagnostics(self, _event=None):
        """Publish the status (diagnostic_updater; called every ``~diagnostics_period``)."""
        self.updater.force_update()

    def _status(self, stat):
        """The published and rejected counts (WARN if a pose was rejected since the last status)."""
        with self.lock:
            rejected, seq = dict(self.rejected), self.seq
        total = sum(rejected.values())
        new = total - self.diag_before
        self.diag_before = total
        if new > 0:
            stat.summary(DiagnosticStatus.WARN, "%d motion-capture poses rejected in the last period (%s)" % (
                new, ", ".join("%s %d" % kv for kv in sorted(rejected.items()))))
        else:
            stat.summary(DiagnosticStatus.OK, "%d measurements published" % seq)
        stat.add("published", str(seq))
        for r, n in sorted(rejected.items()):
            stat.add("rejected/%s" % r, str(n))
        return stat

    def _publish(self, sensor, model, stamp, z, _due=None):
        with self.lock:   # numbered and sent in one step: a gap at the fusion node is a lost measurement
            self.seq += 1
            self._publish_locked(sensor, model, stamp, z, self.seq)

    def _publish_locked(self, sensor, model, stamp, z, seq):
        msg = MeasurementMsg()
        msg.header = convert.header(stamp, self.frame)
        msg.source = "%s/vicon" % self.robot
        msg.seq = seq
        msg.sensor = sensor.kind
        msg.variables = [v.name for v in model.variables]
        msg.landmark = -1
        msg.value = z.tolist()
        msg.covariance = model.R.ravel().tolist()
        self.pub.publish(msg)

    def _take(self, key, stamp):
        """True if a measurement of sensor ``key`` is due at ``stamp`` (rate limit), else None."""
        with self.lock:
            last = self.last.get(key)
            if last is not None and stamp - last < self.sensor_min_period - 1e-9:
                return None
            self.last[key] = stamp
            return True

    def _noise(self, model, stamp):
        """:math:`v = L e`, :math:`LL^T = R`, :math:`e \\sim N(0, I)` drawn from (seed, robot, sensor, stamp)."""
        rng = np.random.default_rng([self.seed, self.robot_index, self.sensor_index[model.name],
                                     int(stamp.secs), int(stamp.nsecs)])
        return np.linalg.cholesky(model.R) @ rng.standard_normal(model.dim)

    def _pose_ok(self, pose):
        """A pose is checked before it touches any state (the rate limiter included): finite and
        bounded position (``integrity.value_max``), a stamp not more than ``integrity.stamp_future``
        ahead of the clock. Rejections are counted per reason (``rejected``) and logged throttled."""
        p = pose.pose.position
        t = pose.header.stamp.to_sec()
        g = self.sc.integrity
        if not all(math.isfinite(x) for x in (p.x, p.y, t)):
            reason = "non_finite"
        elif max(abs(p.x), abs(p.y)) > g.value_max:
            reason = "out_of_bounds"
        else:
            now = rospy.get_rostime().to_sec()
            if now > 0 and t > now + g.stamp_future:
                reason = "future_stamp"
            else:
                return True
        with self.lock:
            self.rejected[reason] = self.rejected.get(reason, 0) + 1
            n = self.rejected[reason]
        self.throttle.log(reason, "%s: motion-capture pose rejected (%s), %d so far" % (self.robot, reason, n))
        return False

    def _target_cb(self, pose, args):
        sensor, model, bias = args
        if not self._pose_ok(pose):
            return
        st = pose.header.stamp
        seq = self._take(model.name, st.to_sec())
        if seq is None:
            return
        p = np.array([pose.pose.position.x, pose.pose.position.y])
        self._publish(sensor, model, st.to_sec(), p + bias + self._noise(model, st), seq)

    def _own_cb(self, pose, sensors):
        if self._pose_ok(pose):
            self._bias(sensors, pose.header.stamp)

    def _bias(self, sensors, st):
        for sensor, model, bias in sensors:
            seq = self._take(model.name, st.to_sec())
            if seq is not None:
                self._publish(sensor, model, st.to_sec(), bias + self._noise(model, st), seq)


def main():
    rospy.init_node(NODE)
    try:
        ViconNode()
    except (params.ParamError, FgddfError) as e:
        params.fail(rospy.get_name(), e)
    rospy.spin()
