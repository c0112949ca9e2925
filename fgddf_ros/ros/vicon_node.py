"""Vicon-style measurement node: motion-capture poses in, a robot's measurements out.

Subscribes to ``<topic_prefix>/<body>/pose`` (geometry_msgs/PoseStamped, as published by
vrpn_client_ros; remap as needed) for the robot's targets and its own body, and
publishes on ``measurements`` (fgddf_ros/Measurement), stamped with the pose time:

* relative target measurements :math:`y = [x_t, y_t] + s + v` for each ``biased_position``
  sensor, on each pose of the target body;
* landmark measurements :math:`m = s + v` for each ``bias`` sensor, on each pose of the
  robot's own body (``robots.<robot>.vicon_body``), or every dt if it has none;
* range and bearing (:mod:`fgddf_ros.sim.relative`) for a robot with a pose variable and a
  ``vicon_body``: its pose :math:`r = [x, y, \\psi]` is the body's position and yaw
  (:math:`\\psi = \\operatorname{atan2}(2(wz + xy), 1 - 2(y^2 + z^2))` of the normalised
  quaternion), and

  .. math::
      z = \\begin{bmatrix}\\|p - [x, y]\\|\\\\
      \\operatorname{atan2}(p_y - y, p_x - x) - \\psi\\end{bmatrix} + v,
      \\quad\\text{bearing wrapped to } (-\\pi, \\pi]

  - ``range_bearing_landmarks``: one measurement per landmark :math:`p` on each pose of the
    robot's own body (``landmark`` = the landmark's index in the sensor's list);
  - ``range_bearing_target``: on each pose of the target's body, :math:`p` its position, with the
    robot's own pose of the same stamp (the latest one kept, used if its stamp is within dt/2 of
    the target's; a target pose that arrives first waits for it, one per sensor). A target pose
    that finds no robot pose within dt/2 is rejected ``no_robot_pose``.

  A point further than the sensor's ``max_range`` (scenario key, default unlimited) from the
  robot, or nearer than its ``min_range`` (blind zone, default 0), is not measured: counted
  ``out_of_range`` in the diagnostics (not a rejection). The
  message has ``sensor`` = the sensor type, ``variables`` = the model's variables in order
  (``[pose]`` or ``[pose, target]``), ``landmark`` = the index or -1, ``covariance`` = the
  sensor's R.

``s`` is the robot's true bias (``variables.<S>.truth`` in the scenario) and
:math:`v \\sim \\mathcal N(0, R)` with the sensor's R. The noise is a function of
(seed, robot, model, stamp): each draw comes from a generator seeded with
``[seed, robot index, model index, stamp sec, stamp nsec]`` (the model's index in the robot's
models in sensor order: the sensor's index when every sensor has one model), so two runs with the
same seed give the same value for the same sensor model and stamp whatever the order in which the
subscriber threads run, and whichever poses the rate limit skipped.

Private parameters: ``~scenario`` (required), ``~robot`` (required), ``~seed`` (int, 0),
``~topic_prefix`` (scenario's ``vicon.topic_prefix``), ``~sensor_min_period`` (float s, 0.5 dt:
per sensor model, poses closer than this to the previous measurement are skipped; the fusion node's
parameter of the same name must not exceed it; ``~min_period``, its former name, is read with a
deprecation warning), ``~connect_wait``
(float s, 2.0: before it takes the first pose, the node waits at most this long (wall) for the
subscribers of ``measurements`` that the master already lists - the fusion node, a recorder - to
connect, so that a robot started after the recorder has its first measurements in the bag; a
replay needs every measurement the fusion node used), ``~diagnostics_period`` (float s, 1.0).

A pose is checked before it is used: a finite position within ``integrity.value_max``, a stamp
at most ``integrity.stamp_future`` ahead of the clock and, where the yaw is used (the robot's own
body with range-bearing sensors), a finite quaternion of norm above 1e-6; else it is rejected
(``non_finite``, ``out_of_bounds``, ``future_stamp``, ``bad_quaternion``) and produces nothing.

On ``/diagnostics`` (diagnostic_updater: status ``<node>: measurements``, e.g.
``robot2/vicon: measurements``) it reports the measurements published, the points out of range
(``out_of_range``) and the poses rejected per reason (``rejected/<reason>``); WARN in a period that
rejected any.
"""
import math
import threading

import numpy as np
import rospy
import diagnostic_updater
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped

from ..engine.errors import FgddfError, ModelError
from ..msg import Measurement as MeasurementMsg
from ..runtime.node_settings import SENSOR_MIN_PERIOD_SHARE
from ..sim.relative import measure, within_range, yaw_of_quaternion
from . import connections, convert, params
from .throttle import ReasonThrottle

NODE = "fgddf_vicon"


#: sensor types measured from the robot's own pose (position and yaw of its body)
RELATIVE = ("range_bearing_landmarks", "range_bearing_target")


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
        self.lock = threading.Lock()   # seq, the rate limiter and the robot pose are shared by subscriber threads
        self.updater = diagnostic_updater.Updater()   # /diagnostics: "<node>: measurements"
        self.updater.setHardwareID(robot)
        self.updater.add("measurements", self._status)
        self.diag_before = 0   # poses rejected up to the last diagnostics
        period = params.number("diagnostics_period", 1.0, 0.01)
        self.seq = 0
        self.rejected = {}    # reason -> poses rejected
        self.out_of_range = 0   # range-bearing measurements not produced: the point beyond max_range
        self.throttle = ReasonThrottle(rospy.logwarn, 5.0)
        self.last = {}        # model -> stamp of its last measurement (rate limit)
        self.subs = []
        rb = sc.robots[robot]
        self.model_index = {m: j for j, m in enumerate(rb.models)}   # noise stream of each model
        self.chol = {m: np.linalg.cholesky(m.R) for m in rb.models}   # L, L L^T = R, once per model
        self.half_dt = 0.5 * sc.dt
        self.robot_pose = None   # (stamp s, [x, y, yaw]) of the robot's own body, the newest
        self.pending = {}        # target model -> (stamp s, stamp, [x, y], sensor) waiting for the robot pose
        bias_sensors, self.landmarks, relative = [], [], False
        for sensor in rb.sensors:
            m = sensor.models[0]
            if sensor.kind == "biased_position":
                t, s = m.variables
                truth = self._truth(s)
                topic = "%s/%s/pose" % (prefix, sc.vicon.bodies[t])
                self.subs.append(rospy.Subscriber(topic, PoseStamped, self._target_cb,
                                                  callback_args=(sensor, m, truth), queue_size=200))
                rospy.loginfo("%s: %s from %s" % (robot, m.name, topic))
            elif sensor.kind == "bias":
                bias_sensors.append((sensor, m, self._truth(m.variables[0])))
            elif sensor.kind in RELATIVE:
                if not rb.vicon_body:
                    rospy.logwarn("%s: sensor %s needs the robot's own motion-capture body "
                                  "(robots.%s.vicon_body): not produced" % (robot, sensor.kind, robot))
                    continue
                relative = True
                if sensor.kind == "range_bearing_landmarks":
                    self.landmarks += [(sensor, lm, i) for i, lm in enumerate(sensor.models)]
                else:
                    topic = "%s/%s/pose" % (prefix, sc.vicon.bodies[m.target])
                    self.subs.append(rospy.Subscriber(topic, PoseStamped, self._rb_target_cb,
                                                      callback_args=(sensor, m), queue_size=200))
                    rospy.loginfo("%s: %s from %s and its own body" % (robot, m.name, topic))
            else:
                rospy.logwarn("%s: sensor %s is not produced from motion capture" % (robot, sensor.kind))
        self.bias_sensors, self.relative = bias_sensors, relative
        if (bias_sensors or relative) and rb.vicon_body:
            topic = "%s/%s/pose" % (prefix, rb.vicon_body)
            self.subs.append(rospy.Subscriber(topic, PoseStamped, self._own_cb, queue_size=200))
        elif bias_sensors:
            self.timer = rospy.Timer(rospy.Duration(sc.dt), lambda e: self._bias(bias_sensors, rospy.Time.now()))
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
        """The published, out-of-range and rejected counts (WARN if a pose was rejected since the
        last status)."""
        with self.lock:
            rejected, seq, out = dict(self.rejected), self.seq, self.out_of_range
        total = sum(rejected.values())
        new = total - self.diag_before
        self.diag_before = total
        if new > 0:
            stat.summary(DiagnosticStatus.WARN, "%d motion-capture poses rejected in the last period (%s)" % (
                new, ", ".join("%s %d" % kv for kv in sorted(rejected.items()))))
        else:
            stat.summary(DiagnosticStatus.OK, "%d measurements published" % seq)
        stat.add("published", str(seq))
        stat.add("out_of_range", str(out))
        for r, n in sorted(rejected.items()):
            stat.add("rejected/%s" % r, str(n))
        return stat

    def _publish(self, sensor, model, stamp, z, landmark=-1):
        with self.lock:   # numbered and sent in one step: a gap at the fusion node is a lost measurement
            self.seq += 1
            self._publish_locked(sensor, model, stamp, z, self.seq, landmark)

    def _publish_locked(self, sensor, model, stamp, z, seq, landmark=-1):
        msg = MeasurementMsg()
        msg.header = convert.header(stamp, self.frame)
        msg.source = "%s/vicon" % self.robot
        msg.seq = seq
        msg.sensor = sensor.kind
        msg.variables = [v.name for v in model.variables]
        msg.landmark = int(landmark)
        msg.value = z.tolist()
        msg.covariance = model.R.ravel().tolist()
        self.pub.publish(msg)

    def _take(self, model, stamp):
        """True if a measurement of ``model`` is due at ``stamp`` (rate limit), else None."""
        with self.lock:
            last = self.last.get(model)
            if last is not None and stamp - last < self.sensor_min_period - 1e-9:
                return None
            self.last[model] = stamp
            return True

    def _noise(self, model, stamp):
        """:math:`v = L e`, :math:`LL^T = R`, :math:`e \\sim N(0, I)` drawn from (seed, robot, model, stamp)."""
        rng = np.random.default_rng([self.seed, self.robot_index, self.model_index[model],
                                     int(stamp.secs), int(stamp.nsecs)])
        return self.chol[model] @ rng.standard_normal(model.dim)

    def _reject(self, reason, what="motion-capture pose"):
        """Count a rejected pose under ``reason`` (``rejected/<reason>``) and log it, throttled."""
        with self.lock:
            self.rejected[reason] = self.rejected.get(reason, 0) + 1
            n = self.rejected[reason]
        self.throttle.log(reason, "%s: %s rejected (%s), %d so far" % (self.robot, what, reason, n))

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
        self._reject(reason)
        return False

    def _yaw(self, pose):
        """The yaw of a pose's orientation, or None with the pose rejected (``non_finite``: a
        component is not finite; ``bad_quaternion``: the quaternion cannot be normalised)."""
        o = pose.pose.orientation
        yaw = yaw_of_quaternion(o.x, o.y, o.z, o.w)
        if yaw is None:
            self._reject("non_finite" if not all(math.isfinite(c) for c in (o.x, o.y, o.z, o.w))
                         else "bad_quaternion")
        return yaw

    def _target_cb(self, pose, args):
        sensor, model, bias = args
        if not self._pose_ok(pose):
            return
        st = pose.header.stamp
        seq = self._take(model, st.to_sec())
        if seq is None:
            return
        p = np.array([pose.pose.position.x, pose.pose.position.y])
        self._publish(sensor, model, st.to_sec(), p + bias + self._noise(model, st))

    def _own_cb(self, pose):
        if not self._pose_ok(pose):
            return
        st = pose.header.stamp
        if self.relative:
            yaw = self._yaw(pose)
            if yaw is None:
                return
            r = np.array([pose.pose.position.x, pose.pose.position.y, yaw])
            t = st.to_sec()
            for sensor, model, i in self.landmarks:
                self._relative(sensor, model, st, r, None, i)
            due, missed = [], 0
            with self.lock:
                if self.robot_pose is None or t >= self.robot_pose[0]:
                    self.robot_pose = (t, r)
                for model, (tp, stp, xy, sensor) in list(self.pending.items()):
                    if abs(tp - t) <= self.half_dt + 1e-9:
                        due.append((sensor, model, stp, xy))
                    elif tp < t - self.half_dt:   # the robot pose of its stamp did not come
                        missed += 1
                    else:
                        continue   # newer: waits for a later robot pose
                    del self.pending[model]
            for _ in range(missed):
                self._reject("no_robot_pose", "target pose")
            for sensor, model, stp, xy in due:
                self._relative(sensor, model, stp, r, xy)
        if self.bias_sensors:
            self._bias(self.bias_sensors, st)

    def _rb_target_cb(self, pose, args):
        """A target pose for a ``range_bearing_target`` sensor: measured from the robot pose of the
        same stamp (within dt/2), now or when that robot pose arrives."""
        sensor, model = args
        if not self._pose_ok(pose):
            return
        st = pose.header.stamp
        t = st.to_sec()
        xy = np.array([pose.pose.position.x, pose.pose.position.y])
        r, missed = None, False
        with self.lock:
            rp = self.robot_pose
            if rp is not None and abs(rp[0] - t) <= self.half_dt + 1e-9:
                r = rp[1]
            elif rp is None or t > rp[0]:   # its robot pose is still to come
                missed = self.pending.get(model) is not None   # a waiting one that never found it
                self.pending[model] = (t, st, xy, sensor)
            else:
                missed = True   # older than the newest robot pose by more than dt/2
        if missed:
            self._reject("no_robot_pose", "target pose")
        if r is not None:
            self._relative(sensor, model, st, r, xy)

    def _relative(self, sensor, model, st, r, xy, landmark=-1):
        """Publish ``model``'s range and bearing from robot pose ``r`` (to target position ``xy``, or
        its landmark) at stamp ``st``, unless out of the sensor's ``max_range`` (counted) or not due."""
        t = st.to_sec()
        if not within_range(model, r, sensor.max_range, xy, sensor.min_range):
            with self.lock:
                self.out_of_range += 1
            return
        if self._take(model, t) is None:
            return
        try:
            z = measure(model, r, xy, self._noise(model, st))
        except ModelError:   # the robot on the point: no bearing
            self._reject("too_close", "range-bearing measurement")
            return
        self._publish(sensor, model, t, z, landmark)

    def _bias(self, sensors, st):
        for sensor, model, bias in sensors:
            seq = self._take(model, st.to_sec())
            if seq is not None:
                self._publish(sensor, model, st.to_sec(), bias + self._noise(model, st))


def main():
    rospy.init_node(NODE)
    try:
        ViconNode()
    except (params.ParamError, FgddfError) as e:
        params.fail(rospy.get_name(), e)
    rospy.spin()
